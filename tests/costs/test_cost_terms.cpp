#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <utility>

#include "sightline/constraints/obstacle_distance.hpp"
#include "sightline/costs/action_cost.hpp"
#include "sightline/costs/autodiff_cost.hpp"
#include "sightline/costs/avoidance_cost.hpp"
#include "sightline/costs/navigation_cost.hpp"
#include "sightline/costs/perception_cost.hpp"
#include "sightline/diff/derivative_checker.hpp"

namespace sightline {
namespace {

using M = QuadrotorModel;
constexpr double kTol = 1e-6;  // ordinary points

struct Sampler {
  std::mt19937 rng;
  explicit Sampler(unsigned seed) : rng(seed) {}
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }
  Vector3 vec(double a, double b) { return Vector3(uni(a, b), uni(a, b), uni(a, b)); }
  M::State state(double angle = 0.5) {
    M::State x;
    x << vec(-5, 5), vec(-3, 3), uni(-angle, angle), uni(-angle, angle), uni(-3.1, 3.1);
    return x;
  }
  M::Input input() { return M::Input(uni(5, 20), uni(-0.45, 0.45), uni(-0.45, 0.45), uni(-1, 1)); }
  Vector3 unit() {
    Vector3 v;
    do v = vec(-1, 1);
    while (v.norm() < 0.1 || v.norm() > 1.0);
    return v.normalized();
  }
};

template <class Term>
void expect_jacobians_ok(const Term& term, const NodeContext& c, const Environment& env, const M::State& x,
                         const M::Input& u, double tol = kTol) {
  const DerivativeReport rep = check_term(term, c, env, x, u);
  ASSERT_TRUE(rep.ok(tol)) << term.name() << " at node " << c.k << ": " << rep.to_string() << "\n x = "
                           << x.transpose();
}

/// A term's own add_gauss_newton() against the model Ocp forms from evaluate(): the same cost
/// bit for bit, and 2 J'J, 2 J'r to rounding, added to what `out` already holds.
template <class Term>
void expect_gauss_newton_model_of_evaluate(const Term& term, const NodeContext& c, const Environment& env,
                                           const M::State& x, const M::Input& u) {
  typename Term::Residual r;
  typename Term::JacobianX Jx;
  typename Term::JacobianU Ju;
  detail::evaluate_term(term, c, env, x, u, r, &Jx, &Ju);
  NodeQuadratic<M::nx, M::nu> start;
  start.Q.setConstant(1.0);
  start.S.setConstant(2.0);
  start.R.setConstant(3.0);
  start.q.setConstant(4.0);
  start.r.setConstant(5.0);
  start.cost = 0.0;
  NodeQuadratic<M::nx, M::nu> out = start;
  detail::add_term_gauss_newton(term, c, env, x, u, out);
  EXPECT_EQ(out.cost, r.squaredNorm()) << term.name() << " at node " << c.k;
  const auto near = [&](const auto& got, const auto& want, const char* what) {
    const double scale = std::max(1.0, want.cwiseAbs().maxCoeff());
    EXPECT_LE((got - want).cwiseAbs().maxCoeff(), 1e-13 * scale) << term.name() << " " << what << " at node " << c.k;
  };
  near(out.Q, start.Q + 2.0 * Jx.transpose() * Jx, "Q");
  near(out.q, start.q + 2.0 * Jx.transpose() * r, "q");
  if (c.terminal) {
    EXPECT_EQ(out.S, start.S);
    EXPECT_EQ(out.R, start.R);
    EXPECT_EQ(out.r, start.r);
  } else {
    near(out.S, start.S + 2.0 * Ju.transpose() * Jx, "S");
    near(out.R, start.R + 2.0 * Ju.transpose() * Ju, "R");
    near(out.r, start.r + 2.0 * Ju.transpose() * r, "r");
  }
}

// ---------------------------------------------------------------- navigation and action
TEST(NavigationCost, ValueIsTheQuadraticFormAndJacobianIsExact) {
  Sampler s(10);
  M::State qd;
  qd << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  Matrix<9, 9> Q = qd.asDiagonal();
  Q(0, 1) = Q(1, 0) = 0.5;  // a non-diagonal, positive definite weight
  NavigationCost term(Q, 2.0 * Q);
  term.set_horizon(10);
  const Environment env;
  for (int trial = 0; trial < 50; ++trial) {
    const M::State x = s.state(), xr = s.state();
    const int k = trial % 11;
    term.set_reference(k, xr);
    NavigationCost::Residual r;
    const NodeContext c{k, 0.2 * k, k == 10};
    term.evaluate(c, x, M::Input::Zero(), r, nullptr, nullptr);
    const M::State e = x - xr;
    const double expected = e.dot((k == 10 ? 2.0 : 1.0) * Q * e);
    EXPECT_NEAR(r.squaredNorm(), expected, 1e-9 * std::max(1.0, expected));
    expect_jacobians_ok(term, c, env, x, s.input());
  }
}

TEST(NavigationCost, ItsGaussNewtonModelIsTheOneOfItsResidual) {
  Sampler s(12);
  M::State qd;
  qd << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  Matrix<9, 9> dense = qd.asDiagonal();
  dense(0, 1) = dense(1, 0) = 0.5;
  const Environment env;
  // Diagonal weights (the defaults' path), then a non-diagonal stage weight with a diagonal
  // terminal one, stage and terminal nodes.
  for (const auto& [Q, QN] : {std::pair{NavigationCost::default_Q(), NavigationCost::default_QN()},
                              std::pair{dense, Matrix<9, 9>(2.0 * Matrix<9, 9>(qd.asDiagonal()))}}) {
    NavigationCost term(Q, QN);
    term.set_horizon(10);
    for (int trial = 0; trial < 22; ++trial) {
      const int k = trial % 11;
      term.set_reference(k, s.state());
      expect_gauss_newton_model_of_evaluate(term, {k, 0.2 * k, k == 10}, env, s.state(), s.input());
    }
  }
}

TEST(NavigationCost, UsesThePerNodeReference) {
  NavigationCost term;
  term.set_horizon(3);
  M::State a = M::State::Zero(), b = M::State::Constant(1.0);
  term.set_reference(a);
  term.set_reference(2, b);
  NavigationCost::Residual r;
  term.evaluate({2, 0.4, false}, b, M::Input::Zero(), r, nullptr, nullptr);
  EXPECT_EQ(r.norm(), 0.0);
  term.evaluate({1, 0.2, false}, b, M::Input::Zero(), r, nullptr, nullptr);
  EXPECT_GT(r.norm(), 0.0);
}

TEST(ActionCost, ValueAndJacobian) {
  Sampler s(11);
  ActionCost term;
  const Environment env;
  ActionCost::Residual r;
  // Zero at the default reference (hover), only where the thrust weight is zero otherwise.
  term.evaluate({0, 0.0, false}, M::State::Zero(), M().hover_input(), r, nullptr, nullptr);
  EXPECT_EQ(r.norm(), 0.0);
  for (int trial = 0; trial < 50; ++trial) {
    const M::Input u = s.input();
    term.evaluate({0, 0.0, false}, M::State::Zero(), u, r, nullptr, nullptr);
    const M::Input e = u - M().hover_input();
    EXPECT_NEAR(r.squaredNorm(), e.dot(ActionCost::default_R() * e), 1e-9);
    expect_jacobians_ok(term, {0, 0.0, false}, env, s.state(), u);
  }
  EXPECT_FALSE(term.active_at({10, 2.0, true}));
}

TEST(ActionCost, ItsGaussNewtonModelIsTheOneOfItsResidual) {
  Sampler s(13);
  Matrix<4, 4> dense = ActionCost::default_R();
  dense(0, 0) = 2.0;
  dense(1, 2) = dense(2, 1) = 30.0;  // positive definite, not diagonal
  const Environment env;
  for (const Matrix<4, 4>& R : {ActionCost::default_R(), dense}) {
    const ActionCost term(R, s.input());
    for (int trial = 0; trial < 10; ++trial)
      expect_gauss_newton_model_of_evaluate(term, {trial, 0.2 * trial, false}, env, s.state(), s.input());
  }
}

// ---------------------------------------------------------------- perception
/// A hovering vehicle at the origin facing +x; the target placed at bearing alpha from the
/// optical axis, in the plane of the image's x axis.
struct CameraScene {
  PerceptionCost term;
  Environment env;
  M::State x = M::State::Zero();
  void place_target(double alpha, double range, double azimuth = 0.0) {
    const CameraParams& cam = term.params().camera;
    const Vector3 dir_C(std::sin(alpha) * std::cos(azimuth), std::sin(alpha) * std::sin(azimuth), std::cos(alpha));
    env.target = cam.p_BC + cam.R_BC * (range * dir_C);  // body = world here
  }
};

TEST(PerceptionCost, ProjectsThePaperPinholeModel) {
  CameraScene sc;
  // A target on the optical axis projects to the image centre: zero cost.
  sc.place_target(0.0, 5.0);
  PerceptionCost::Residual r;
  sc.term.evaluate({0, 0, false}, sc.env, sc.x, M::Input::Zero(), r, nullptr, nullptr);
  EXPECT_LT(r.norm(), 1e-9);
  // Off-axis: s = f * (x/z, y/z) and c_p = s' H s with H = h diag(1/f_c, 1/f_r).
  sc.place_target(0.3, 5.0, 0.7);
  const auto pr = project_target(sc.term.params().camera, sc.x, sc.env.target, 1.2);
  const CameraParams& cam = sc.term.params().camera;
  EXPECT_NEAR(pr.s.x(), cam.fx * pr.p_CL.x() / pr.p_CL.z(), 1e-9);
  EXPECT_NEAR(pr.s.y(), cam.fy * pr.p_CL.y() / pr.p_CL.z(), 1e-9);
  EXPECT_NEAR(pr.s.norm(), cam.fx * std::tan(0.3), 1e-6);  // fx == fy
  sc.term.evaluate({0, 0, false}, sc.env, sc.x, M::Input::Zero(), r, nullptr, nullptr);
  const double h = sc.term.params().h;
  EXPECT_NEAR(r.squaredNorm(), h * (pr.s.x() * pr.s.x() / cam.cols + pr.s.y() * pr.s.y() / cam.rows), 1e-9);
}

TEST(PerceptionCost, CameraLooksForwardAndDown) {
  // Level vehicle at 1 m height, target 10 m ahead at 1 m: above the pitched-down optical axis
  // (image y < 0, upper half) and centred horizontally.
  CameraScene sc;
  sc.x[M::kPz] = 1.0;
  sc.env.target = Vector3(10.0, 0.055, 1.0 - 0.05);  // straight ahead of the camera centre
  const auto pr = project_target(sc.term.params().camera, sc.x, sc.env.target, 1.2);
  EXPECT_GT(pr.p_CL.z(), 9.0);
  EXPECT_NEAR(pr.s.x(), 0.0, 1e-9);
  EXPECT_NEAR(pr.s.y(), -448.1 * std::tan(0.21), 1e-6);
}

TEST(PerceptionCost, ResidualGrowsMonotonicallyAndStaysFiniteBehindTheCamera) {
  CameraScene sc;
  double last = -1.0;
  const double alpha0 = sc.term.params().extension_angle;
  for (double alpha = 0.0; alpha < std::numbers::pi - 1e-3; alpha += 0.01) {
    sc.place_target(alpha, 3.0, 0.4);
    PerceptionCost::Residual r;
    PerceptionCost::JacobianX J;
    PerceptionCost::JacobianU Ju;
    sc.term.evaluate({0, 0, false}, sc.env, sc.x, M::Input::Zero(), r, &J, &Ju);
    ASSERT_TRUE(r.allFinite() && J.allFinite()) << "alpha " << alpha;
    EXPECT_GT(r.norm(), last) << "alpha " << alpha;
    last = r.norm();
    // The camera plane (alpha = pi/2) and beyond: the gradient still turns the camera towards
    // the target, i.e. reducing the bearing reduces the cost.
    if (alpha > alpha0 + 0.05 && alpha < 3.0) {
      sc.place_target(alpha - 1e-4, 3.0, 0.4);
      PerceptionCost::Residual r2;
      sc.term.evaluate({0, 0, false}, sc.env, sc.x, M::Input::Zero(), r2, nullptr, nullptr);
      EXPECT_LT(r2.norm(), r.norm());
    }
  }
}

TEST(PerceptionCost, ContinuousAcrossTheExtensionAngle) {
  CameraScene sc;
  const double a0 = sc.term.params().extension_angle;
  PerceptionCost::Residual r1, r2;
  PerceptionCost::JacobianX J1, J2;
  PerceptionCost::JacobianU Ju;
  sc.place_target(a0 - 1e-9, 4.0, 1.1);
  sc.term.evaluate({0, 0, false}, sc.env, sc.x, M::Input::Zero(), r1, &J1, &Ju);
  sc.place_target(a0 + 1e-9, 4.0, 1.1);
  sc.term.evaluate({0, 0, false}, sc.env, sc.x, M::Input::Zero(), r2, &J2, &Ju);
  EXPECT_LT((r1 - r2).norm(), 1e-6 * r1.norm());
  EXPECT_LT((J1 - J2).norm(), 1e-6 * J1.norm());  // C^1: the Jacobian is continuous too
}

TEST(PerceptionCost, JacobiansMatchFiniteDifferencesEverywhere) {
  Sampler s(12);
  CameraScene sc;
  const double a0 = sc.term.params().extension_angle;
  for (int trial = 0; trial < 2000; ++trial) {
    const bool terminal = trial % 5 == 0;
    const NodeContext c{terminal ? 10 : 1, 0.2, terminal};
    const M::State x = s.state(trial % 3 == 0 ? 1.4 : 0.5);  // large attitudes too
    sc.env.target = x.segment<3>(0) + s.unit() * s.uni(0.3, 25.0);
    const auto pr = project_target(sc.term.params().camera, x, sc.env.target, a0);
    // Near the C^1 seam the second derivative jumps; central differences straddling it err by
    // O(h * jump), so the tolerance there is 1e-4. Straight behind, the direction of s is
    // undefined (a critical point of any smooth bearing cost): skip within 1e-3 rad of it.
    if (std::numbers::pi - pr.bearing() < 1e-3) continue;
    const double tol = std::abs(pr.bearing() - a0) < 1e-3 ? 1e-4 : kTol;
    expect_jacobians_ok(sc.term, c, sc.env, x, s.input(), tol);
  }
  // The hard places, explicitly: image border, camera plane, just behind it.
  for (double alpha : {0.69, 0.78, a0 - 0.01, a0 + 0.01, std::numbers::pi / 2, 2.5, 3.1}) {
    for (double range : {0.3, 2.0, 30.0}) {
      sc.place_target(alpha, range, 0.3);
      expect_jacobians_ok(sc.term, {1, 0.2, false}, sc.env, sc.x, M().hover_input());
    }
  }
}

TEST(PerceptionCost, ItsGaussNewtonModelIsTheOneOfItsResidual) {
  Sampler s(16);
  CameraScene sc;
  for (int trial = 0; trial < 60; ++trial) {
    const bool terminal = trial % 5 == 0;
    const M::State x = s.state(trial % 3 == 0 ? 1.4 : 0.5);
    // In view, beyond the extension angle and behind the camera alike.
    sc.env.target = x.segment<3>(0) + s.unit() * s.uni(0.3, 25.0);
    expect_gauss_newton_model_of_evaluate(sc.term, {terminal ? 10 : 1, 0.2, terminal}, sc.env, x, s.input());
  }
}

// ---------------------------------------------------------------- avoidance
TEST(EllipsoidShaping, GrowsWithSizeUncertaintyAndAlongTheMotion) {
  const EllipsoidShaping sh;
  Obstacle o;
  o.size = Vector3(0.2, 0.2, 0.2);
  const Vector3 a0 = sh.semi_axes(o);
  EXPECT_NEAR(a0.x(), 0.1 * std::sqrt(3.0) + 0.32, 1e-12);
  o.uncertainty = 0.05;
  EXPECT_NEAR(sh.semi_axes(o).x() - a0.x(), 0.15, 1e-12);
  o.uncertainty = 0.0;
  o.velocity = Vector3(0.4, 0.0, 0.0);  // moving along x: stretched along x only
  const Vector3 a1 = sh.semi_axes(o);
  EXPECT_NEAR(a1.x() - a0.x(), 0.2, 1e-12);
  EXPECT_EQ(a1.y(), a0.y());
  EXPECT_EQ(a1.z(), a0.z());
  // The box's corners lie inside the ellipsoid (q <= 1 at a corner, before the body radius).
  EllipsoidShaping bare = sh;
  bare.body_radius = 0.0;
  o = Obstacle{};
  o.size = Vector3(0.15, 0.15, 4.0);
  const Vector3 corner = 0.5 * o.size;
  EXPECT_LE(corner.dot(bare.weights(o).cwiseProduct(corner)), 1.0 + 1e-12);
}

TEST(AvoidanceCost, IsTheInverseEllipsoidSumAndFiniteAtTheCentre) {
  Environment env;
  Obstacle a, b;
  a.position = Vector3(1.0, 0.0, 1.0);
  b.position = Vector3(-1.0, 2.0, 0.5);
  b.weight = 50.0;
  env.obstacles.push_back(a);
  env.obstacles.push_back(b);
  AvoidanceCost term;
  M::State x = M::State::Zero();
  x.segment<3>(0) = Vector3(0.3, 0.4, 0.8);
  AvoidanceCost::Residual r;
  term.evaluate({0, 0, false}, env, x, M::Input::Zero(), r, nullptr, nullptr);
  double expected = 0.0;
  for (int i = 0; i < 2; ++i) {
    const Vector3 d = x.segment<3>(0) - env.obstacles[i].position;
    expected += env.obstacles[i].weight / (d.dot(env.obstacles.weights(i).cwiseProduct(d)) + 0.01);
  }
  EXPECT_NEAR(r.squaredNorm(), expected, 1e-12 * expected);
  EXPECT_EQ(r.tail<kMaxObstacles - 2>().norm(), 0.0);  // empty slots contribute nothing
  // At the obstacle's centre: finite, w / eps.
  x.segment<3>(0) = a.position;
  AvoidanceCost::JacobianX J;
  AvoidanceCost::JacobianU Ju;
  term.evaluate({0, 0, false}, env, x, M::Input::Zero(), r, &J, &Ju);
  EXPECT_TRUE(r.allFinite() && J.allFinite());
  EXPECT_NEAR(r[0] * r[0], 5.0 / 0.01, 1e-9);
}

TEST(AvoidanceCost, TheSquaredShapeIsTheWeightOverTheSquaredEllipsoid) {
  // The reference implementation's least squares: residual 1 / q with weight w, cost w / q^2.
  Environment env;
  Obstacle a, b;
  a.position = Vector3(1.0, 0.0, 1.0);
  b.position = Vector3(-1.0, 2.0, 0.5);
  b.weight = 50.0;
  env.obstacles.push_back(a);
  env.obstacles.push_back(b);
  AvoidanceCost inverse;
  AvoidanceCost squared(0.01, AvoidanceShape::inverse_squared);
  EXPECT_EQ(squared.shape(), AvoidanceShape::inverse_squared);
  EXPECT_EQ(to_string(squared.shape()), "inverse_squared");
  M::State x = M::State::Zero();
  AvoidanceCost::Residual ri, rs;
  for (const Vector3& p : {Vector3(0.3, 0.4, 0.8), Vector3(0.9, 0.1, 1.1), Vector3(3.0, -2.0, 2.0)}) {
    x.segment<3>(0) = p;
    inverse.evaluate({0, 0, false}, env, x, M::Input::Zero(), ri, nullptr, nullptr);
    squared.evaluate({0, 0, false}, env, x, M::Input::Zero(), rs, nullptr, nullptr);
    double expected = 0.0;
    for (int i = 0; i < 2; ++i) {
      const Vector3 d = p - env.obstacles[i].position;
      const double q = d.dot(env.obstacles.weights(i).cwiseProduct(d)) + 0.01;
      expected += env.obstacles[i].weight / (q * q);
      // Per obstacle: the squared residual is the inverse one's squared over sqrt(w).
      EXPECT_NEAR(rs[i], ri[i] * ri[i] / std::sqrt(env.obstacles[i].weight), 1e-12 * rs[i]);
    }
    EXPECT_NEAR(rs.squaredNorm(), expected, 1e-12 * expected);
    EXPECT_EQ(rs.tail<kMaxObstacles - 2>().norm(), 0.0);
  }
  // Steeper near the ellipsoid (q < 1), flatter beyond it (q > 1), equal at q + eps = 1.
  x.segment<3>(0) = a.position + Vector3(0.0, 0.0, 0.05);
  inverse.evaluate({0, 0, false}, env, x, M::Input::Zero(), ri, nullptr, nullptr);
  squared.evaluate({0, 0, false}, env, x, M::Input::Zero(), rs, nullptr, nullptr);
  EXPECT_GT(rs[0] * rs[0], ri[0] * ri[0]);
  // At the centre: finite, w / eps^2.
  x.segment<3>(0) = a.position;
  AvoidanceCost::JacobianX J;
  AvoidanceCost::JacobianU Ju;
  squared.evaluate({0, 0, false}, env, x, M::Input::Zero(), rs, &J, &Ju);
  EXPECT_TRUE(rs.allFinite() && J.allFinite());
  EXPECT_NEAR(rs[0] * rs[0], 5.0 / (0.01 * 0.01), 1e-6);
}

TEST(AvoidanceCost, PredictsMovingObstaclesAlongTheHorizon) {
  Environment env;
  Obstacle o;
  o.position = Vector3(0.0, 0.0, 1.0);
  o.velocity = Vector3(0.5, 0.0, 0.0);
  env.obstacles.push_back(o);
  AvoidanceCost term;
  M::State x = M::State::Zero();
  x.segment<3>(0) = Vector3(0.5, 0.0, 1.0);  // where the obstacle will be at t = 1 s
  AvoidanceCost::Residual r0, r1;
  term.evaluate({0, 0.0, false}, env, x, M::Input::Zero(), r0, nullptr, nullptr);
  term.evaluate({5, 1.0, false}, env, x, M::Input::Zero(), r1, nullptr, nullptr);
  EXPECT_NEAR(r1[0] * r1[0], 5.0 / 0.01, 1e-9);
  EXPECT_LT(r0[0], r1[0]);
}

TEST(AvoidanceCost, JacobiansMatchFiniteDifferencesIncludingCentimetresAway) {
  Sampler s(13);
  for (int trial = 0; trial < 2000; ++trial) {
    const AvoidanceCost term(0.01, trial % 4 < 2 ? AvoidanceShape::inverse : AvoidanceShape::inverse_squared);
    Environment env;
    const M::State x = s.state();
    const int n = 1 + trial % kMaxObstacles;
    for (int i = 0; i < n; ++i) {
      Obstacle o;
      // Some obstacles within centimetres of the vehicle, some metres away.
      const double dist = trial % 3 == 0 ? s.uni(0.0, 0.03) : s.uni(0.1, 5.0);
      o.position = x.segment<3>(0) + dist * s.unit();
      o.velocity = trial % 2 ? s.vec(-0.6, 0.6) : Vector3::Zero();
      o.size = s.vec(0.1, 3.0);
      o.uncertainty = s.uni(0.0, 0.05);
      o.weight = s.uni(1.0, 50.0);
      env.obstacles.push_back(o);
    }
    const NodeContext c{trial % 10, 0.2 * (trial % 10), false};
    expect_jacobians_ok(term, c, env, x, s.input());
  }
}

TEST(AvoidanceCost, ItsGaussNewtonModelIsTheOneOfItsResidual) {
  Sampler s(15);
  for (int trial = 0; trial < 180; ++trial) {
    const AvoidanceCost term(0.01, trial % 4 < 2 ? AvoidanceShape::inverse : AvoidanceShape::inverse_squared);
    Environment env;
    const M::State x = s.state();
    const int n = trial % (kMaxObstacles + 1);  // 0 .. all slots
    for (int i = 0; i < n; ++i) {
      Obstacle o;
      o.position = x.segment<3>(0) + s.uni(0.05, 4.0) * s.unit();
      o.velocity = trial % 2 ? s.vec(-0.6, 0.6) : Vector3::Zero();
      o.size = s.vec(0.1, 3.0);
      o.weight = s.uni(1.0, 50.0);
      env.obstacles.push_back(o);
    }
    expect_gauss_newton_model_of_evaluate(term, {trial % 10, 0.2 * (trial % 10), false}, env, x, s.input());
  }
}

TEST(ObstacleDistance, ValueAndJacobian) {
  Sampler s(14);
  int interior = 0;  // trials whose closest approach lies strictly inside the swept interval
  for (int trial = 0; trial < 600; ++trial) {
    const double sweep = trial % 2 == 0 ? 0.0 : 0.2;
    Environment env;
    const M::State x = s.state();
    for (int i = 0; i < 3; ++i) {
      Obstacle o;
      o.position = x.segment<3>(0) + s.uni(0.0, 3.0) * s.unit();
      o.velocity = s.vec(-0.5, 0.5);
      o.d_min = s.uni(0.5, 2.0);
      env.obstacles.push_back(o);
    }
    const NodeContext c{3, 0.6, false};
    ObstacleDistance::Values g;
    ObstacleDistance::Jacobian J;
    ObstacleDistance::distances(c, env, x, g, &J, sweep);
    for (int i = 0; i < 3; ++i) {
      // The row is the minimum of d(tau)' W d(tau) over tau in [0, sweep] (fine grid check).
      const Vector3 d0 = x.segment<3>(0) - env.obstacles.predicted_position(i, 0.6);
      const Vector3 dv = x.segment<3>(M::kVx) - env.obstacles[i].velocity;
      const Vector3 w = env.obstacles.weights(i);
      double grid_min = d0.dot(w.cwiseProduct(d0));
      for (int j = 1; j <= 2000; ++j) {
        const Vector3 d = d0 - (sweep * j / 2000.0) * dv;
        grid_min = std::min(grid_min, d.dot(w.cwiseProduct(d)));
      }
      const double row = g[i] + env.obstacles[i].d_min;
      EXPECT_LE(row, grid_min + 1e-12);
      EXPECT_NEAR(row, grid_min, 1e-6 * (1.0 + grid_min));
      if (sweep > 0.0 && J.block<1, 3>(i, M::kVx).norm() > 0.0) ++interior;
    }
    const DerivativeReport rep = compare_jacobian<kMaxObstacles, 9>(
        [&](const M::State& xx, ObstacleDistance::Values& out) {
          ObstacleDistance::distances(c, env, xx, out, nullptr, sweep);
        },
        x, J);
    ASSERT_TRUE(rep.ok(kTol)) << rep.to_string();
  }
  EXPECT_GT(interior, 50);  // the swept branch with its velocity columns is exercised
}

TEST(ObstacleDistance, SpeedMarginValueAndJacobian) {
  // c = f(tau*) - d_min - kappa phi(s), s = -2 d_k' W dv the node's closing rate: against its
  // definition computed here, and its Jacobian (position and velocity) against differences,
  // with the sweep off and on, on both sides of the smoothed ramp.
  Sampler s(16);
  const double delta = 1.0;
  int approaching = 0, ramp = 0, receding = 0;
  for (int trial = 0; trial < 800; ++trial) {
    const double sweep = trial % 2 == 0 ? 0.0 : 0.2;
    const double kappa = (trial / 2) % 2 == 0 ? 0.1 : 0.35;
    Environment env;
    M::State x = s.state();
    x.segment<3>(M::kVx) = s.vec(-4.0, 4.0);  // fast passes
    for (int i = 0; i < 3; ++i) {
      Obstacle o;
      o.position = x.segment<3>(0) + s.uni(0.1, 3.0) * s.unit();
      o.velocity = s.vec(-0.5, 0.5);
      o.d_min = s.uni(0.5, 2.0);
      env.obstacles.push_back(o);
    }
    const NodeContext c{3, 0.6, false};
    ObstacleDistance::Values g, g0;
    ObstacleDistance::Jacobian J;
    ObstacleDistance::distances(c, env, x, g, &J, sweep, kappa, delta);
    ObstacleDistance::distances(c, env, x, g0, nullptr, sweep);  // without the margin
    for (int i = 0; i < 3; ++i) {
      const Vector3 dk = x.segment<3>(0) - env.obstacles.predicted_position(i, 0.6);
      const Vector3 dv = x.segment<3>(M::kVx) - env.obstacles[i].velocity;
      const double rate = -2.0 * dk.dot(env.obstacles.weights(i).cwiseProduct(dv));
      double phi = 0.0;
      if (rate >= delta) {
        phi = rate - 0.5 * delta;
        ++approaching;
      } else if (rate > 0.0) {
        phi = 0.5 * rate * rate / delta;
        ++ramp;
      } else {
        ++receding;
      }
      EXPECT_NEAR(g[i], g0[i] - kappa * phi, 1e-12 * (1.0 + std::abs(g0[i]) + kappa * phi));
      if (rate > 0.0) {
        // Approaching: the closest approach is at the node, the row is the node's q - kappa phi.
        const double q = dk.dot(env.obstacles.weights(i).cwiseProduct(dk));
        EXPECT_NEAR(g0[i] + env.obstacles[i].d_min, q, 1e-12 * (1.0 + q));
      } else {
        EXPECT_EQ(g[i], g0[i]) << "receding: the row without the margin";
      }
    }
    const DerivativeReport rep = compare_jacobian<kMaxObstacles, 9>(
        [&](const M::State& xx, ObstacleDistance::Values& out) {
          ObstacleDistance::distances(c, env, xx, out, nullptr, sweep, kappa, delta);
        },
        x, J);
    ASSERT_TRUE(rep.ok(kTol)) << "trial " << trial << ": " << rep.to_string();
  }
  EXPECT_GT(approaching, 200);
  EXPECT_GT(ramp, 10);
  EXPECT_GT(receding, 200);
}

TEST(ObstacleDistance, TheSpeedMarginIsASettingThatTightensApproachingRows) {
  ObstacleDistanceSettings st;
  EXPECT_EQ(st.speed_margin, 0.0);  // off by default
  st.sweep = true;
  st.speed_margin = 0.2;
  const ObstacleDistance with(st);
  st.speed_margin = 0.0;
  const ObstacleDistance without(st);
  Environment env;
  Obstacle o;
  o.position = Vector3(2.0, 0.0, 1.0);
  env.obstacles.push_back(o);
  M::State x = M::State::Zero();
  x.segment<3>(0) = Vector3(0.0, 0.0, 1.0);
  const NodeContext c{1, 0.2, false, 0.2};
  for (double vx : {3.0, -3.0}) {  // towards the obstacle, then away from it
    x[M::kVx] = vx;
    PathRows<9, kMaxObstacles> a, b;
    with.append_rows(c, env, x, a, 0, true);
    without.append_rows(c, env, x, b, 0, true);
    ASSERT_EQ(a.count, 1);
    ASSERT_EQ(b.count, 1);
    EXPECT_EQ(a.lower[0], b.lower[0]);
    if (vx > 0.0)
      EXPECT_LT(a.g[0], b.g[0] - 0.1);
    else
      EXPECT_EQ(a.g[0], b.g[0]);
  }
  st.speed_margin = -0.1;
  try {
    ObstacleDistance bad(st);
    ADD_FAILURE() << "a negative speed margin was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("ObstacleDistance.speed_margin"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- user terms by autodiff
struct PreferredAltitude {
  static constexpr int nr = 1;
  double altitude = 2.0;
  double sqrt_weight = 3.0;
  template <class T>
  void operator()(const NodeContext&, const Environment&, const Eigen::Matrix<T, 9, 1>& x,
                  const Eigen::Matrix<T, 4, 1>&, Eigen::Matrix<T, 1, 1>& r) const {
    r[0] = sqrt_weight * (x[M::kPz] - altitude);
  }
};

struct HeadingToTarget {  // nonlinear in x and u: exercises the chain rule
  static constexpr int nr = 2;
  template <class T>
  void operator()(const NodeContext&, const Environment& env, const Eigen::Matrix<T, 9, 1>& x,
                  const Eigen::Matrix<T, 4, 1>& u, Eigen::Matrix<T, 2, 1>& r) const {
    using std::atan2;
    using std::sin;
    const T dx = T(env.target.x()) - x[0], dy = T(env.target.y()) - x[1];
    r[0] = sin(x[M::kYaw] - atan2(dy, dx));
    r[1] = u[M::kYawRateCmd] * x[M::kVx] * 0.1;
  }
};

TEST(AutoDiffCost, MatchesHandDerivativesAndFiniteDifferences) {
  Sampler s(15);
  AutoDiffCost<PreferredAltitude, QuadrotorModel> alt("altitude");
  AutoDiffCost<HeadingToTarget, QuadrotorModel> head("heading", {}, TermNodes::all);
  Environment env;
  EXPECT_EQ(alt.name(), "altitude");
  EXPECT_FALSE(alt.active_at({10, 2.0, true}));
  EXPECT_TRUE(head.active_at({10, 2.0, true}));
  for (int trial = 0; trial < 200; ++trial) {
    const M::State x = s.state();
    const M::Input u = s.input();
    AutoDiffCost<PreferredAltitude, QuadrotorModel>::Residual r;
    AutoDiffCost<PreferredAltitude, QuadrotorModel>::JacobianX Jx;
    AutoDiffCost<PreferredAltitude, QuadrotorModel>::JacobianU Ju;
    alt.evaluate({0, 0, false}, env, x, u, r, &Jx, &Ju);
    EXPECT_NEAR(r[0], 3.0 * (x[2] - 2.0), 1e-12);
    EXPECT_EQ(Jx(0, M::kPz), 3.0);
    EXPECT_EQ(Jx.norm(), 3.0);
    EXPECT_EQ(Ju.norm(), 0.0);
    env.target = s.vec(-10, 10);
    expect_jacobians_ok(head, {0, 0, false}, env, x, u);
  }
}

// ---------------------------------------------------------------- the checker catches errors
struct WrongAltitude : AutoDiffCost<PreferredAltitude, QuadrotorModel> {
  WrongAltitude() : AutoDiffCost<PreferredAltitude, QuadrotorModel>("wrong") {}
  void evaluate(const NodeContext& c, const Environment& e, const State& x, const Input& u, Residual& r,
                JacobianX* Jx, JacobianU* Ju) const {
    AutoDiffCost<PreferredAltitude, QuadrotorModel>::evaluate(c, e, x, u, r, Jx, Ju);
    if (Jx) (*Jx)(0, M::kPz) *= 1.0 + 1e-4;  // a subtly wrong derivative
  }
};

TEST(DerivativeChecker, CatchesAWrongJacobian) {
  const WrongAltitude wrong;
  const Environment env;
  const DerivativeReport rep = check_term(wrong, {0, 0, false}, env, M::State::Constant(0.3), M().hover_input());
  EXPECT_FALSE(rep.ok(kTol)) << rep.to_string();
  EXPECT_EQ(rep.row, 0);
  EXPECT_EQ(rep.col, M::kPz);
  EXPECT_NEAR(rep.max_error, 1e-4, 1e-7);  // |3e-4| relative to |3|
}

TEST(CostTerms, CanBeSwitchedOffAndAreNamed) {
  NavigationCost nav;
  ActionCost act;
  PerceptionCost per;
  AvoidanceCost avo;
  EXPECT_EQ(nav.name(), "navigation");
  EXPECT_EQ(act.name(), "action");
  EXPECT_EQ(per.name(), "perception");
  EXPECT_EQ(avo.name(), "avoidance");
  EXPECT_TRUE(per.enabled());
  per.set_enabled(false);
  EXPECT_FALSE(per.enabled());
  static_assert(CostTerm<NavigationCost, M> && CostTerm<ActionCost, M> && CostTerm<PerceptionCost, M> &&
                CostTerm<AvoidanceCost, M> && CostTerm<AutoDiffCost<PreferredAltitude, QuadrotorModel>, M>);
}

}  // namespace
}  // namespace sightline
