// The exact Hessian (docs/solver.md, "Exact Hessian"): Ocp::add_curvature and OcpNlp's exact
// Hessian against finite differences of their own exact gradients, and solve() with it against
// the Gauss-Newton SQP and Ipopt on the same NLP.
#include "support/allocation_counter.hpp"  // first: before anything includes Eigen
#include "support/paper_instance.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "sightline/config.hpp"
#include "sightline/diff/derivative_checker.hpp"
#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#endif

namespace sightline {
namespace {

using M = QuadrotorModel;
using Solver = SqpSolver<PaperOcp>;
using Vec13 = Vector<13>;
using Mat13 = Matrix<13, 13>;

/// The paper's problem with every curvature source on: obstacles (swept rows or node rows,
/// with or without the speed margin), the field-of-view rows, perception and avoidance costs
/// (either shape).
PaperOcp curvature_problem(unsigned seed, bool sweep, double speed_margin = 0.0,
                           AvoidanceShape shape = AvoidanceShape::inverse) {
  PaperProblemSettings ps;
  ps.obstacles.sweep = sweep;
  ps.obstacles.speed_margin = speed_margin;
  ps.field_of_view.mode = ConstraintMode::soft;
  PaperOcp ocp = sightline_test::paper_instance(seed, 3, ps).ocp;
  ocp.term<AvoidanceCost>().set_shape(shape);
  return ocp;
}

/// A state near the straight flight of the instance, moving and tilted.
M::State random_state(std::mt19937& rng) {
  std::uniform_real_distribution<double> pos(-0.5, 3.0), vel(-2.0, 2.0), ang(-0.4, 0.4);
  M::State x;
  x << pos(rng), 0.3 * pos(rng), 1.0 + 0.2 * pos(rng), vel(rng), vel(rng), vel(rng), ang(rng), ang(rng), 2.0 * ang(rng);
  return x;
}

TEST(Ocp, AddCurvatureIsTheHessianOfTheNodeLagrangian) {
  // Q, S, R of node_quadratic() plus add_curvature() against central differences of the exact
  // gradient of  w sum |r|^2 + lambda' Phi(x, u) + y' g(x)  (node_quadratic's q, r; A, B; rows).
  std::mt19937 rng(3);
  std::normal_distribution<double> mult(0.0, 20.0);
  int checked = 0;
  for (int variant = 0; variant < 4; ++variant) {
    const bool sweep = variant % 2 == 1;
    const bool levers = variant >= 2;  // the speed margin (rows by differences) and w / q^2
    const PaperOcp ocp = curvature_problem(5 + sweep, sweep, levers ? 0.15 : 0.0,
                                           levers ? AvoidanceShape::inverse_squared : AvoidanceShape::inverse);
    auto ws = ocp.curvature_workspace();
    const int N = ocp.horizon();
    for (int trial = 0; trial < 30; ++trial) {
      for (int k : {0, 1, N / 2, N}) {
        const M::State x = random_state(rng);
        const M::Input u = M::Input(9.0 + mult(rng) * 0.05, 0.1, -0.2, 0.3);
        const double weight = trial % 3 == 0 ? 0.5 : 1.0;
        M::State lambda;
        for (int i = 0; i < 9; ++i) lambda[i] = mult(rng);
        if (k == N) lambda.setZero();
        PaperOcp::RowMultipliers y{};
        for (auto& v : y) v = mult(rng);
        const auto grad = [&](const Vec13& z, Vec13& g) {
          const M::State xz = z.head<9>();
          const M::Input uz = z.tail<4>();
          PaperOcp::Quadratic q;
          ocp.node_quadratic(k, xz, uz, q);
          g.setZero();
          g.head<9>() = weight * q.q;
          if (k < N) {
            g.tail<4>() = weight * q.r;
            M::State xn;
            M::StateJacobian A;
            M::InputJacobian B;
            ocp.integrate(xz, uz, xn, A, B);
            g.head<9>() += A.transpose() * lambda;
            g.tail<4>() += B.transpose() * lambda;
          }
          if (k >= 1) {
            PaperOcp::Rows rows;
            ocp.path_rows(k, xz, rows);
            for (int r = 0; r < rows.count; ++r) g.head<9>() += y[static_cast<std::size_t>(r)] * rows.J.row(r).transpose();
          }
        };
        PaperOcp::Quadratic q;
        ocp.node_quadratic(k, x, u, q);
        Mat13 H = Mat13::Zero();
        ocp.add_curvature(k, x, u, weight, lambda, y, ws, H);
        H.topLeftCorner<9, 9>() += weight * q.Q;
        if (k < N) {
          H.bottomLeftCorner<4, 9>() += weight * q.S;
          H.topRightCorner<9, 4>() += weight * q.S.transpose();
          H.bottomRightCorner<4, 4>() += weight * q.R;
        }
        Vec13 z;
        z << x, u;
        // add_curvature differences the analytic Jacobians of perception and rows forward
        // (step 1.5e-8): a few 1e-7 relative.
        DerivativeCheckSettings cs;
        cs.tolerance = 2e-5;
        DerivativeReport rep = compare_jacobian<13, 13>(grad, z, H, cs);
        if (k == N) {  // the terminal node has no input: compare the state block only
          Mat13 Hn = H;
          Hn.rightCols<4>().setZero();
          Hn.bottomRows<4>().setZero();
          const auto gradx = [&](const Vec13& zz, Vec13& g) {
            Vec13 zx = zz;
            zx.tail<4>() = u;
            grad(zx, g);
            g.tail<4>().setZero();
          };
          rep = compare_jacobian<13, 13>(gradx, z, Hn, cs);
        }
        ASSERT_TRUE(rep.ok(cs.tolerance)) << "variant " << variant << " node " << k << " trial " << trial << ": "
                                          << rep.to_string();
        ASSERT_LT((H - H.transpose()).cwiseAbs().maxCoeff(), 1e-9 * (1.0 + H.cwiseAbs().maxCoeff()));
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 480);
}

TEST(PerceptionCost, ProjectionCurvatureMatchesFiniteDifferences) {
  // d^2 (rho . s) / dx^2 in closed form against central differences of the analytic ds/dx, at
  // targets all around the camera; beyond the extension angle it declines (returns false).
  const CameraParams cam;
  std::mt19937 rng(6);
  std::normal_distribution<double> n(0.0, 1.0);
  int closed = 0, declined = 0;
  for (int trial = 0; trial < 400; ++trial) {
    M::State x = random_state(rng);
    const Vector3 target = x.head<3>() + Vector3(4.0 * n(rng), 4.0 * n(rng), 2.0 * n(rng));
    const Vector2 rho(n(rng), n(rng));
    Mat13 H = Mat13::Zero();
    if (!add_projection_curvature(cam, x, target, 1.2, rho, H)) {
      EXPECT_TRUE(H.isZero(0.0));
      const TargetProjection pr = project_target(cam, x, target, 1.2);
      EXPECT_TRUE(pr.extended || !(pr.p_CL.z() > 0.0)) << "declined inside the pinhole region";
      ++declined;
      continue;
    }
    const auto grad = [&](const Vector<9>& z, Vector<9>& g) {
      Matrix<2, 9> J;
      project_target(cam, z, target, 1.2, &J);
      g = J.transpose() * rho;
    };
    const DerivativeReport rep = compare_jacobian<9, 9>(grad, x, Matrix<9, 9>(H.topLeftCorner<9, 9>()));
    ASSERT_TRUE(rep.ok(1e-6)) << "trial " << trial << ": " << rep.to_string();
    EXPECT_TRUE(H.rightCols<4>().isZero(0.0));
    ++closed;
  }
  EXPECT_GT(closed, 100);
  EXPECT_GT(declined, 10);
}

// A term's add_cost_curvature(scale) is scale sum_i r_i d^2 r_i: the Jacobian of J(z)' r(x)
// with r held at x, differenced from the analytic J, and H is added to, not overwritten.
template <class Term>
void expect_cost_curvature_matches_finite_differences(unsigned seed, int& closed, int& declined,
                                                      AvoidanceShape shape = AvoidanceShape::inverse) {
  const PaperOcp ocp = curvature_problem(9, false, 0.0, shape);
  const auto& term = ocp.term<Term>();
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    M::State x = random_state(rng);
    if (trial % 2) x[M::kYaw] += 3.0 * n(rng);  // the target also off the image, or behind
    const NodeContext c = ocp.node(1 + trial % ocp.horizon());
    typename Term::Residual r;
    term.evaluate(c, ocp.environment(), x, ocp.hover(), r, nullptr, nullptr);
    const double scale = 0.5 + trial % 3;
    const Mat13 H0 = Mat13::Identity();
    Mat13 H = H0;
    if (!term.add_cost_curvature(c, ocp.environment(), x, ocp.hover(), scale, H)) {
      EXPECT_TRUE(H == H0) << "trial " << trial << ": declined but changed H";
      ++declined;
      continue;
    }
    ++closed;
    const auto grad = [&](const Vector<9>& z, Vector<9>& g) {
      typename Term::Residual rz;
      typename Term::JacobianX Jx;
      typename Term::JacobianU Ju;
      term.evaluate(c, ocp.environment(), z, ocp.hover(), rz, &Jx, &Ju);
      g = scale * (Jx.transpose() * r);  // r fixed at r(x)
    };
    const DerivativeReport rep = compare_jacobian<9, 9>(grad, x, Matrix<9, 9>((H - H0).topLeftCorner<9, 9>()));
    ASSERT_TRUE(rep.ok(1e-6)) << "trial " << trial << ": " << rep.to_string();
    EXPECT_TRUE((H - H0).rightCols<4>().isZero(0.0)) << "trial " << trial;
  }
}

TEST(PerceptionCost, CostCurvatureMatchesFiniteDifferences) {
  int closed = 0, declined = 0;
  expect_cost_curvature_matches_finite_differences<PerceptionCost>(8, closed, declined);
  EXPECT_GT(closed, 100);
  EXPECT_GT(declined, 5);  // beyond the extension angle: Ocp differences the Jacobian there
}

TEST(AvoidanceCost, CostCurvatureMatchesFiniteDifferences) {
  int closed = 0, declined = 0;
  expect_cost_curvature_matches_finite_differences<AvoidanceCost>(7, closed, declined);
  EXPECT_EQ(declined, 0);
  expect_cost_curvature_matches_finite_differences<AvoidanceCost>(17, closed, declined,
                                                                  AvoidanceShape::inverse_squared);
  EXPECT_EQ(declined, 0);
  EXPECT_EQ(closed, 400);
}

TEST(Ocp, AddCurvatureAddsNothingForLinearTermsAndZeroMultipliers) {
  // No obstacles, perception off: every term is affine in (x, u); with zero multipliers the
  // Gauss-Newton model is the exact Hessian, and add_curvature leaves H as it was.
  PaperOcp ocp = make_paper_ocp();
  ocp.term<PerceptionCost>().set_enabled(false);
  auto ws = ocp.curvature_workspace();
  Mat13 H = Mat13::Identity();
  ocp.add_curvature(3, hover_state(Vector3(1.0, 2.0, 3.0)), ocp.hover(), 1.0, M::State::Zero(),
                    PaperOcp::RowMultipliers{}, ws, H);
  EXPECT_TRUE((H.array() == Mat13::Identity().array()).all());
}

TEST(OcpNlp, ExactHessianIsTheHessianOfItsLagrangian) {
  // Ipopt's view: sigma grad f + J' lambda, from gradient() and jacobian_values(), differenced
  // against hessian_values() (lower triangle) at a random point with random multipliers.
  const PaperOcp ocp = curvature_problem(8, true);
  OcpNlp<PaperOcp> nlp(ocp, hover_state(Vector3(0.0, 0.1, 1.0)));
  nlp.set_hessian(HessianModel::exact);
  const int n = nlp.num_variables(), m = nlp.num_constraints();
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0.0, 0.2), mult(0.0, 10.0);
  Eigen::VectorXd w0(n), lambda(m);
  nlp.initial_guess(w0);
  for (int i = 0; i < n; ++i) w0[i] += noise(rng);
  for (int i = 0; i < m; ++i) lambda[i] = mult(rng);
  const double sigma = 0.7;
  const int nnz = nlp.jacobian_nonzeros();
  Eigen::VectorXi jr(nnz), jc(nnz);
  nlp.jacobian_structure(jr, jc);
  const auto lagrangian_gradient = [&](const Eigen::VectorXd& w) {
    Eigen::VectorXd g(n), vals(nnz);
    nlp.gradient(w, g);
    g *= sigma;
    nlp.jacobian_values(w, vals);
    for (int e = 0; e < nnz; ++e) g[jc[e]] += lambda[jr[e]] * vals[e];
    return g;
  };
  const int hn = nlp.hessian_nonzeros();
  Eigen::VectorXi hr(hn), hc(hn);
  Eigen::VectorXd hv(hn);
  nlp.hessian_structure(hr, hc);
  nlp.hessian_values(w0, sigma, lambda, hv);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  for (int e = 0; e < hn; ++e) {
    H(hr[e], hc[e]) += hv[e];
    if (hr[e] != hc[e]) H(hc[e], hr[e]) += hv[e];
  }
  double worst = 0.0;
  for (int j = 0; j < n; ++j) {
    const double h = 1e-5 * std::max(1.0, std::abs(w0[j]));
    Eigen::VectorXd wp = w0, wm = w0;
    wp[j] += h;
    wm[j] -= h;
    const Eigen::VectorXd col = (lagrangian_gradient(wp) - lagrangian_gradient(wm)) / (2.0 * h);
    for (int i = 0; i < n; ++i) worst = std::max(worst, std::abs(H(i, j) - col[i]) / std::max(1.0, std::abs(col[i])));
  }
  EXPECT_LT(worst, 2e-5);
  // The Gauss-Newton one differs (the problem has curvature beyond it).
  nlp.set_hessian(HessianModel::gauss_newton);
  Eigen::VectorXd gv(hn);
  nlp.hessian_values(w0, sigma, lambda, gv);
  EXPECT_GT((gv - hv).cwiseAbs().maxCoeff(), 1.0);
}

/// One instance solved to 1e-7 from the same start twice: with the Gauss-Newton Hessian (gn, a)
/// and with the exact one (ex, b).
struct SolvedBothWays {
  Solver gn, ex;
  Solver::Summary a, b;
  explicit SolvedBothWays(const sightline_test::PaperInstance& in)
      : gn(in.ocp, settings(HessianModel::gauss_newton)),
        ex(in.ocp, settings(HessianModel::exact)),
        a(gn.solve(in.x0)),
        b(ex.solve(in.x0)) {}
  static RtiSettings settings(HessianModel h) {
    RtiSettings rs;
    rs.tolerance = 1e-7;
    rs.max_iterations = 2000;
    rs.solve_hessian = h;
    return rs;
  }
};

TEST(RtiSolver, ExactHessianSolveReachesTheGaussNewtonSolutionInFewerIterations) {
  int exact_total = 0, gn_total = 0, fallbacks = 0;
  for (int obstacles : {0, 1, 3}) {
    for (unsigned seed = 1; seed <= 3; ++seed) {
      const SolvedBothWays s(sightline_test::paper_instance(200 * obstacles + seed, obstacles));
      const auto &a = s.a, &b = s.b;
      ASSERT_EQ(a.status, SolverStatus::solved) << "obstacles " << obstacles << " seed " << seed;
      ASSERT_EQ(b.status, SolverStatus::solved) << "obstacles " << obstacles << " seed " << seed;
      EXPECT_EQ(a.gauss_newton_fallbacks, 0);
      EXPECT_LE(b.gauss_newton_fallbacks, b.sqp_iterations + 1);
      EXPECT_LT(b.stationarity, 1e-7);
      EXPECT_LT(b.defect, 1e-7);
      EXPECT_NEAR(a.objective, b.objective, 1e-7 * std::abs(a.objective)) << "obstacles " << obstacles;
      double du = 0.0;
      for (int k = 0; k < s.gn.ocp().horizon(); ++k)
        du = std::max(du, (s.gn.inputs()[k] - s.ex.inputs()[k]).cwiseAbs().maxCoeff());
      EXPECT_LT(du, 1e-4) << "obstacles " << obstacles << " seed " << seed;
      exact_total += b.sqp_iterations;
      gn_total += a.sqp_iterations;
      fallbacks += b.gauss_newton_fallbacks;
    }
  }
  // Locally quadratic against linear convergence: several times fewer QPs in all.
  EXPECT_LT(3 * exact_total, gn_total) << "exact " << exact_total << ", Gauss-Newton " << gn_total;
  RecordProperty("exact_iterations", exact_total);
  RecordProperty("gauss_newton_fallbacks", gn_total);
  RecordProperty("gauss_newton_fallbacks", fallbacks);
}

TEST(RtiSolver, ExactHessianSolveWithRateAndFieldOfViewRows) {
  // Rate rows (linear: no curvature, and no node of their own) and the soft two-sided image
  // rows (two QP rows per path row, whose multipliers add up) next to the obstacle rows.
  PaperProblemSettings ps;
  ps.ocp.du_max = M::Input(4.0, 0.15, 0.15, 0.4);
  ps.field_of_view.mode = ConstraintMode::soft;
  ps.field_of_view.margin = 150.0;  // a narrow window: the image rows become active
  int exact_total = 0, gn_total = 0;
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const SolvedBothWays s(sightline_test::paper_instance(400 + seed, 2, ps));
    const auto &a = s.a, &b = s.b;
    ASSERT_EQ(a.status, SolverStatus::solved) << "seed " << seed;
    ASSERT_EQ(b.status, SolverStatus::solved) << "seed " << seed;
    EXPECT_NEAR(a.objective, b.objective, 1e-7 * std::abs(a.objective)) << "seed " << seed;
    // Where the image rows' curvature keeps the exact Hessian indefinite, every QP falls back
    // and the iterations are Gauss-Newton's (seed 3: 43 and 43).
    EXPECT_LE(b.sqp_iterations, a.sqp_iterations) << "seed " << seed << ", fallbacks " << b.gauss_newton_fallbacks;
    exact_total += b.sqp_iterations;
    gn_total += a.sqp_iterations;
  }
  EXPECT_LT(exact_total, gn_total);
}

TEST(RtiSolver, IndefiniteExactHessianIsConvexifiedOrReplacedAndStillConverges) {
  // Three obstacles across the path from hover: some of the exact condensed Hessians are not
  // positive definite. Convexified where the active set allows (the default, Gauss-Newton
  // elsewhere) or replaced by Gauss-Newton throughout, solve() converges to the same point.
  int convexified = 0, replaced = 0;
  for (unsigned seed = 1; seed <= 6 && (convexified == 0 || replaced == 0); ++seed) {
    const auto in = sightline_test::paper_instance(300 + seed, 3, {}, 1.5);
    Solver a(in.ocp);
    const auto& ra = a.solve(in.x0);
    ASSERT_EQ(ra.status, SolverStatus::solved) << "seed " << seed;
    RtiSettings rs;
    rs.convexification.method = Convexification::gauss_newton;
    Solver b(in.ocp, rs);
    const auto& rb = b.solve(in.x0);
    ASSERT_EQ(rb.status, SolverStatus::solved) << "seed " << seed;
    EXPECT_EQ(rb.convexified_hessians, 0) << "seed " << seed;
    EXPECT_NEAR(ra.objective, rb.objective, 1e-6 * std::abs(rb.objective)) << "seed " << seed;
    convexified += ra.convexified_hessians;
    replaced += rb.gauss_newton_fallbacks;
  }
  EXPECT_GT(convexified, 0) << "no instance exercised the convexification";
  EXPECT_GT(replaced, 0) << "no instance exercised the Gauss-Newton fallback";
}

TEST(RtiSolver, ExactHessianSolveDoesNotAllocate) {
  const auto in = sightline_test::paper_instance(21, 3);
  Solver s(in.ocp);
  s.solve(in.x0);  // first call: initialisation
  s.reset(in.x0);
  sightline_test::AllocationCounter counter;
  const auto& r = s.solve(in.x0);
  counter.stop();
  EXPECT_EQ(r.status, SolverStatus::solved);
  EXPECT_EQ(counter.all(), 0);
}

TEST(RtiSettings, SolveHessianIsValidated) {
  RtiSettings rs;
  rs.solve_hessian = static_cast<HessianModel>(7);
  try {
    rs.validate();
    FAIL() << "accepted an unknown solve_hessian";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("RtiSettings.solve_hessian"), std::string::npos) << e.what();
  }
  OcpNlp<PaperOcp> nlp(make_paper_ocp(), hover_state(Vector3(0.0, 0.0, 1.0)));
  EXPECT_THROW(nlp.set_hessian(static_cast<HessianModel>(7)), InvalidArgument);
  EXPECT_EQ(nlp.hessian(), HessianModel::gauss_newton);
  EXPECT_EQ(to_string(HessianModel::exact), "exact");
  EXPECT_EQ(to_string(HessianModel::gauss_newton), "gauss_newton");
}

#if SIGHTLINE_HAS_IPOPT
TEST(IpoptSolver, ExactHessianReachesTheSqpSolutionInFewerIterations) {
  const auto in = sightline_test::paper_instance(31, 1);
  Solver sqp(in.ocp);
  const auto s = sqp.solve(in.x0);
  ASSERT_EQ(s.status, SolverStatus::solved);
  IpoptSettings is;
  is.tolerance = 1e-9;
  IpoptSolver ipopt(is);
  OcpNlp<PaperOcp> gn(in.ocp, in.x0), ex(in.ocp, in.x0);
  ex.set_hessian(HessianModel::exact);
  const IpoptResult a = ipopt.solve(gn), b = ipopt.solve(ex);
  ASSERT_TRUE(a.converged()) << a.message;
  ASSERT_TRUE(b.converged()) << b.message;
  EXPECT_NEAR(b.objective, s.objective, 1e-6 * std::abs(s.objective));
  EXPECT_NEAR(a.objective, b.objective, 1e-6 * std::abs(s.objective));
  EXPECT_LT(b.iterations, a.iterations);
  // IpoptResult::objective is the NLP's objective at the returned point, bit for bit.
  EXPECT_EQ(a.objective, gn.objective(a.w));
  EXPECT_EQ(b.objective, ex.objective(b.w));
}
#endif

}  // namespace
}  // namespace sightline
