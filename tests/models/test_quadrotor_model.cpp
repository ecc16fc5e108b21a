#include "support/allocation_counter.hpp"  // first: before anything includes Eigen

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Eigenvalues>

#include "sightline/diff/derivative_checker.hpp"
#include "sightline/models/quadrotor_model.hpp"
#include "sightline/models/rk4.hpp"
#include "sightline/solvers/condensing.hpp"

namespace sightline {
namespace {

// The condenser tests' row capacity: the paper's (eight obstacle rows, two image rows).
constexpr int kTestRows = kMaxObstacles + 2;
template <int NX, int NU, int NS>
using TestCondenser = Condenser<NX, NU, NS, kTestRows, 2>;

using M = QuadrotorModel;

M::State random_state(std::mt19937& rng, double angle_range) {
  std::uniform_real_distribution<double> pos(-10.0, 10.0), vel(-5.0, 5.0), ang(-angle_range, angle_range);
  M::State x;
  for (int i = 0; i < 3; ++i) x[M::kPx + i] = pos(rng);
  for (int i = 0; i < 3; ++i) x[M::kVx + i] = vel(rng);
  x[M::kRoll] = ang(rng);
  x[M::kPitch] = ang(rng);
  x[M::kYaw] = 3.0 * ang(rng);
  return x;
}

M::Input random_input(std::mt19937& rng) {
  std::uniform_real_distribution<double> t(0.0, 20.0), a(-0.6, 0.6), r(-1.0, 1.0);
  return M::Input(t(rng), a(rng), a(rng), r(rng));
}

TEST(QuadrotorModel, HoverIsAnEquilibrium) {
  const M m;
  M::State x = M::State::Zero();
  x[M::kPz] = 1.0;
  x[M::kYaw] = 0.7;  // any yaw
  M::State xdot;
  m.dynamics(x, m.hover_input(), xdot);
  EXPECT_LT(xdot.cwiseAbs().maxCoeff(), 1e-12) << xdot.transpose();
}

TEST(QuadrotorModel, ThrustDirectionFollowsAttitude) {
  const M m;
  M::State x = M::State::Zero();
  x[M::kPitch] = 0.3;  // nose down about body y accelerates along +x
  M::State xdot;
  m.dynamics(x, m.hover_input(), xdot);
  EXPECT_GT(xdot[M::kVx], 0.0);
  EXPECT_NEAR(xdot[M::kVy], 0.0, 1e-12);
  x[M::kPitch] = 0.0;
  x[M::kRoll] = 0.3;  // right-handed roll about x tilts thrust towards -y
  m.dynamics(x, m.hover_input(), xdot);
  EXPECT_LT(xdot[M::kVy], 0.0);
  // First-order attitude: the steady state of phi is k_phi * phi_cmd.
  x.setZero();
  x[M::kRoll] = m.params().k_roll * 0.2;
  m.dynamics(x, M::Input(kGravity, 0.2, 0.0, 0.0), xdot);
  EXPECT_NEAR(xdot[M::kRoll], 0.0, 1e-12);
}

TEST(QuadrotorModel, JacobiansMatchFiniteDifferences) {
  const M m;
  std::mt19937 rng(1);
  double worst = 0.0;
  for (int trial = 0; trial < 500; ++trial) {
    // Ordinary attitudes and large ones (up to +-1.5 rad roll and pitch).
    const auto x = random_state(rng, trial % 2 ? 1.5 : 0.5);
    const auto u = random_input(rng);
    const DerivativeReport rep = check_model(m, x, u);
    ASSERT_TRUE(rep.ok(1e-6)) << rep.to_string();
    worst = std::max(worst, rep.max_error);
  }
  RecordProperty("worst_relative_error", std::to_string(worst));
}

TEST(QuadrotorModel, StructuredJacobianProductEqualsTheDenseOne) {
  const M m;
  std::mt19937 rng(5);
  for (int trial = 0; trial < 100; ++trial) {
    const auto x = random_state(rng, 1.5);
    const auto u = random_input(rng);
    M::State xdot;
    M::StateJacobian A;
    M::InputJacobian B;
    m.dynamics(x, u, xdot, A, B);
    const M::StateJacobian X = M::StateJacobian::Random();
    M::StateJacobian fast;
    M::jacobian_product(A, X, fast);
    EXPECT_LT((fast - A * X).cwiseAbs().maxCoeff(), 1e-12) << "trial " << trial;
  }
}

TEST(Rk4, SensitivitiesMatchFiniteDifferences) {
  const M m;
  std::mt19937 rng(2);
  for (int substeps : {1, 3}) {
    const Rk4<M> rk(Rk4Settings{substeps});
    for (int trial = 0; trial < 300; ++trial) {
      const auto x = random_state(rng, trial % 2 ? 1.5 : 0.5);
      const auto u = random_input(rng);
      const DerivativeReport rep = check_integrator(m, rk, x, u, 0.2);
      ASSERT_TRUE(rep.ok(1e-6)) << "substeps " << substeps << ": " << rep.to_string();
    }
  }
}

TEST(Rk4, ValueAndSensitivityPathsAgree) {
  const M m;
  const Rk4<M> rk;
  std::mt19937 rng(3);
  const auto x = random_state(rng, 0.5);
  const auto u = random_input(rng);
  M::State a, b;
  M::StateJacobian A;
  M::InputJacobian B;
  rk.integrate(m, x, u, 0.2, a);
  rk.integrate(m, x, u, 0.2, b, A, B);
  EXPECT_EQ(a, b);
}

TEST(Rk4, IsFourthOrder) {
  // Halving the step divides the global error by about 2^4.
  const M m;
  std::mt19937 rng(4);
  const auto x0 = random_state(rng, 0.4);
  const M::Input u(11.0, 0.3, -0.2, 0.5);
  auto solve = [&](int substeps) {
    const Rk4<M> rk(Rk4Settings{substeps});
    M::State x;
    rk.integrate(m, x0, u, 1.0, x);
    return x;
  };
  const M::State ref = solve(1024);
  const double e1 = (solve(8) - ref).norm(), e2 = (solve(16) - ref).norm();
  EXPECT_GT(e1 / e2, 12.0);
  EXPECT_LT(e1 / e2, 24.0);  // 2nd order gives 4, 5th order 32
}

TEST(Rk4, DoesNotAllocate) {
  const M m;
  const Rk4<M> rk(Rk4Settings{2});
  M::State x = M::State::Constant(0.1), xn;
  M::StateJacobian A;
  M::InputJacobian B;
  sightline_test::AllocationCounter counter;
  rk.integrate(m, x, m.hover_input(), 0.2, xn, A, B);
  rk.integrate(m, x, m.hover_input(), 0.2, xn);
  counter.stop();
  EXPECT_EQ(counter.all(), 0);
  EXPECT_TRUE(xn.allFinite());
}

// ------------------------------------------------------------------ second derivatives
using Vec13 = Vector<13>;
using Mat13 = Matrix<13, 13>;

Vec13 stack(const M::State& x, const M::Input& u) {
  Vec13 z;
  z << x, u;
  return z;
}

TEST(QuadrotorModel, DynamicsCurvatureMatchesFiniteDifferences) {
  // H = sum_i w_i d^2 f_i / dz^2: the Jacobian of z -> [A' w; B' w], nonzero only on the
  // declared curvature variables.
  const M m;
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 3.0);
  for (int trial = 0; trial < 300; ++trial) {
    const auto x = random_state(rng, trial % 2 ? 1.5 : 0.5);
    const auto u = random_input(rng);
    M::State w;
    for (int i = 0; i < 9; ++i) w[i] = n(rng);
    M::Curvature C;
    m.dynamics_curvature(x, u, w, C);
    Mat13 H = Mat13::Zero();
    for (std::size_t a = 0; a < M::curvature_variables.size(); ++a)
      for (std::size_t b = 0; b < M::curvature_variables.size(); ++b)
        H(M::curvature_variables[a], M::curvature_variables[b]) = C(static_cast<int>(a), static_cast<int>(b));
    const auto grad = [&](const Vec13& z, Vec13& g) {
      M::State xd;
      M::StateJacobian A;
      M::InputJacobian B;
      m.dynamics(z.head<9>(), z.tail<4>(), xd, A, B);
      g << A.transpose() * w, B.transpose() * w;
    };
    const DerivativeReport rep = compare_jacobian<13, 13>(grad, stack(x, u), H);
    ASSERT_TRUE(rep.ok(1e-6)) << "trial " << trial << ": " << rep.to_string();
    EXPECT_LT((C - C.transpose()).cwiseAbs().maxCoeff(), 1e-14);
  }
}

TEST(Rk4, CurvatureMatchesFiniteDifferencesOfTheSensitivities) {
  // d^2 (lambda' Phi) / dz^2 is the Jacobian of z -> [A' lambda; B' lambda] of the discrete map.
  const M m;
  std::mt19937 rng(12);
  std::normal_distribution<double> n(0.0, 50.0);
  for (int substeps : {1, 3}) {
    const Rk4<M> rk(Rk4Settings{substeps});
    auto ws = rk.curvature_workspace();
    double worst = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
      const auto x = random_state(rng, trial % 2 ? 1.5 : 0.5);
      const auto u = random_input(rng);
      M::State lambda;
      for (int i = 0; i < 9; ++i) lambda[i] = n(rng);
      Mat13 H = Mat13::Zero();
      rk.curvature(m, x, u, 0.2, lambda, ws, H);
      const auto grad = [&](const Vec13& z, Vec13& g) {
        M::State xn;
        M::StateJacobian A;
        M::InputJacobian B;
        rk.integrate(m, z.head<9>(), z.tail<4>(), 0.2, xn, A, B);
        g << A.transpose() * lambda, B.transpose() * lambda;
      };
      const DerivativeReport rep = compare_jacobian<13, 13>(grad, stack(x, u), H);
      ASSERT_TRUE(rep.ok(1e-6)) << "substeps " << substeps << ", trial " << trial << ": " << rep.to_string();
      worst = std::max(worst, rep.max_error);
      ASSERT_LT((H - H.transpose()).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + H.cwiseAbs().maxCoeff()));
    }
    RecordProperty(fmt::format("worst_relative_error_substeps_{}", substeps), std::to_string(worst));
  }
}

TEST(Rk4, CurvaturePassGivesTheSameStateAndSensitivities) {
  // The one-pass overload (used by the exact-Hessian SQP): x_next bitwise as integrate()'s,
  // A and B as the sensitivity overload's to round-off, and H added to what H held.
  const M m;
  std::mt19937 rng(13);
  for (int substeps : {1, 2}) {
    const Rk4<M> rk(Rk4Settings{substeps});
    auto ws = rk.curvature_workspace();
    for (int trial = 0; trial < 50; ++trial) {
      const auto x = random_state(rng, 1.0);
      const auto u = random_input(rng);
      const M::State lambda = M::State::Constant(3.0);
      M::State xa, xb, xc;
      M::StateJacobian A1, A2;
      M::InputJacobian B1, B2;
      rk.integrate(m, x, u, 0.2, xa);
      rk.integrate(m, x, u, 0.2, xb, A1, B1);
      Mat13 H0 = Mat13::Zero(), H1 = Mat13::Identity();
      rk.integrate(m, x, u, 0.2, xc, A2, B2, lambda, ws, H0);
      rk.integrate(m, x, u, 0.2, xc, A2, B2, lambda, ws, H1);
#ifndef __FMA__
      EXPECT_TRUE((xc.array() == xa.array()).all()) << "substeps " << substeps << ", trial " << trial;
#endif
      EXPECT_LT((xc - xb).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_LT((A2 - A1).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_LT((B2 - B1).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_LT((H1 - H0 - Mat13::Identity()).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + H0.cwiseAbs().maxCoeff()));
    }
  }
}

// The quadrotor without its ignored_leading_states (and without its structured product): Rk4
// then propagates every column of the sensitivities and of H, the general path.
struct QuadrotorAllColumns {
  static constexpr int nx = M::nx, nu = M::nu;
  using State = M::State;
  using Input = M::Input;
  using StateJacobian = M::StateJacobian;
  using InputJacobian = M::InputJacobian;
  using Curvature = M::Curvature;
  static constexpr std::array<int, 4> curvature_variables = M::curvature_variables;
  M m;
  void dynamics(const State& x, const Input& u, State& xd) const { m.dynamics(x, u, xd); }
  void dynamics(const State& x, const Input& u, State& xd, StateJacobian& A, InputJacobian& B) const {
    m.dynamics(x, u, xd, A, B);
  }
  void dynamics_curvature(const State& x, const Input& u, const State& w, Curvature& C) const {
    m.dynamics_curvature(x, u, w, C);
  }
};

// QuadrotorModel::rk4_step (what Rk4<QuadrotorModel> takes) against the generic propagation of
// every sensitivity column: the same A and B to round-off, with exactly the same zero and unit
// entries (the condenser's structure test relies on them), and x_next bitwise the same as
// the generic path's and the plain integrate()'s, over attitudes up to 1.5 rad and several
// substeps.
TEST(Rk4, QuadrotorStepEqualsTheGenericPropagation) {
  const M m;
  const QuadrotorAllColumns generic;
  std::mt19937 rng(15);
  for (int substeps : {1, 2, 3}) {
    const Rk4<M> rk(Rk4Settings{substeps});
    const Rk4<QuadrotorAllColumns> rk_generic(Rk4Settings{substeps});
    for (int trial = 0; trial < 200; ++trial) {
      const auto x = random_state(rng, trial % 2 ? 1.5 : 0.5);
      const auto u = random_input(rng);
      const double dt = trial % 3 == 0 ? 0.05 : 0.2;
      M::State xa, xb, xp;
      M::StateJacobian Aa, Ab;
      M::InputJacobian Ba, Bb;
      rk.integrate(m, x, u, dt, xa, Aa, Ba);
      rk_generic.integrate(generic, x, u, dt, xb, Ab, Bb);
      rk.integrate(m, x, u, dt, xp);
      const std::string what = fmt::format("substeps {} trial {}", substeps, trial);
      EXPECT_EQ(xa, xb) << what;
      EXPECT_EQ(xa, xp) << what;
      EXPECT_LE((Aa - Ab).cwiseAbs().maxCoeff(), 1e-14 * (1.0 + Ab.cwiseAbs().maxCoeff())) << what;
      EXPECT_LE((Ba - Bb).cwiseAbs().maxCoeff(), 1e-14 * (1.0 + Bb.cwiseAbs().maxCoeff())) << what;
      EXPECT_TRUE(((Aa.array() == 0.0) == (Ab.array() == 0.0)).all()) << what << "\n" << Aa << "\n" << Ab;
      EXPECT_TRUE(((Ba.array() == 0.0) == (Bb.array() == 0.0)).all()) << what << "\n" << Ba << "\n" << Bb;
      EXPECT_TRUE(((Aa.array() == 1.0) == (Ab.array() == 1.0)).all()) << what;
      EXPECT_TRUE((TestCondenser<9, 4, 3>::has_kinematic_form(Aa))) << what;
    }
  }
}

// QuadrotorModel::rk4_step with lambda (what Rk4<QuadrotorModel> takes for one substep)
// against the generic second-order adjoint over every column: H to round-off, added to what H
// held and nowhere outside the (angles, thrust, commands) block; x_next, A and B bitwise the
// first-order step's. The finite-difference test above checks the same path.
TEST(Rk4, QuadrotorSecondOrderStepEqualsTheGenericPass) {
  const M m;
  const QuadrotorAllColumns generic;
  const Rk4<M> rk;
  const Rk4<QuadrotorAllColumns> rk_generic;
  auto ws = rk_generic.curvature_workspace();
  auto ws_model = rk.curvature_workspace();
  std::mt19937 rng(16);
  std::normal_distribution<double> n(0.0, 20.0);
  for (int trial = 0; trial < 200; ++trial) {
    const auto x = random_state(rng, trial % 2 ? 1.5 : 0.5);
    const auto u = random_input(rng);
    const double dt = trial % 3 == 0 ? 0.05 : 0.2;
    M::State lambda;
    for (int i = 0; i < 9; ++i) lambda[i] = n(rng);
    Mat13 H0;
    for (int i = 0; i < 13; ++i)
      for (int j = 0; j <= i; ++j) H0(i, j) = H0(j, i) = n(rng);
    M::State xa, xb, xc;
    M::StateJacobian Aa, Ab, Ac;
    M::InputJacobian Ba, Bb, Bc;
    Mat13 Ha = H0, Hb = H0;
    m.rk4_step(x, u, dt, xa, Aa, Ba, lambda, Ha);
    rk_generic.integrate(generic, x, u, dt, xb, Ab, Bb, lambda, ws, Hb);
    m.rk4_step(x, u, dt, xc, Ac, Bc);
    const std::string what = fmt::format("trial {}", trial);
    EXPECT_EQ(xa, xc) << what;
    EXPECT_EQ(Aa, Ac) << what;
    EXPECT_EQ(Ba, Bc) << what;
    const double scale = 1.0 + (Hb - H0).cwiseAbs().maxCoeff();
    EXPECT_LE((Ha - Hb).cwiseAbs().maxCoeff(), 1e-13 * scale) << what << "\n" << (Ha - H0) << "\n\n" << (Hb - H0);
    EXPECT_TRUE(Ha.topRows<6>() == H0.topRows<6>()) << what;
    EXPECT_TRUE(Ha.leftCols<6>() == H0.leftCols<6>()) << what;
    EXPECT_EQ(Ha(9, 9), H0(9, 9)) << what;
    EXPECT_LE((Ha - Ha.transpose()).cwiseAbs().maxCoeff(), 1e-15 * (1.0 + Ha.cwiseAbs().maxCoeff())) << what;
    // Rk4 takes this step for one substep.
    Mat13 Hr = H0;
    rk.integrate(m, x, u, dt, xb, Ab, Bb, lambda, ws_model, Hr);
    EXPECT_EQ(Hr, Ha) << what;
  }
}

TEST(Rk4, CurvaturePassSkippingThePositionColumnsMatchesTheFullPass) {
  // The quadrotor's pass skips the position columns (unit vectors in A, zero in H); the
  // general one propagates them. Same x_next, A, B and H to round-off.
  const M m;
  const QuadrotorAllColumns full;
  std::mt19937 rng(14);
  for (int substeps : {1, 2}) {
    const Rk4<M> rk(Rk4Settings{substeps});
    const Rk4<QuadrotorAllColumns> rk_full(Rk4Settings{substeps});
    auto ws = rk.curvature_workspace();
    auto ws_full = rk_full.curvature_workspace();
    for (int trial = 0; trial < 50; ++trial) {
      const auto x = random_state(rng, 1.0);
      const auto u = random_input(rng);
      M::State lambda;
      for (int i = 0; i < 9; ++i) lambda[i] = 10.0 * std::normal_distribution<double>()(rng);
      M::State xa, xb;
      M::StateJacobian Aa, Ab;
      M::InputJacobian Ba, Bb;
      Mat13 Ha = Mat13::Identity(), Hb = Mat13::Identity();
      rk.integrate(m, x, u, 0.2, xa, Aa, Ba, lambda, ws, Ha);
      rk_full.integrate(full, x, u, 0.2, xb, Ab, Bb, lambda, ws_full, Hb);
      const double scale = 1.0 + Hb.cwiseAbs().maxCoeff();
      EXPECT_LT((xa - xb).cwiseAbs().maxCoeff(), 1e-12) << "substeps " << substeps << ", trial " << trial;
      EXPECT_LT((Aa - Ab).cwiseAbs().maxCoeff(), 1e-12) << "substeps " << substeps << ", trial " << trial;
      EXPECT_LT((Ba - Bb).cwiseAbs().maxCoeff(), 1e-12) << "substeps " << substeps << ", trial " << trial;
      EXPECT_LT((Ha - Hb).cwiseAbs().maxCoeff(), 1e-12 * scale) << "substeps " << substeps << ", trial " << trial;
      // The skipped block is exactly what it was: nothing is added on the positions.
      EXPECT_TRUE(Ha.topRows<3>() == Mat13::Identity().topRows<3>());
    }
  }
}

TEST(Rk4, CurvatureDoesNotAllocateWithItsWorkspace) {
  const M m;
  const Rk4<M> rk(Rk4Settings{3});
  auto ws = rk.curvature_workspace();
  Mat13 H = Mat13::Zero();
  sightline_test::AllocationCounter counter;
  rk.curvature(m, M::State::Constant(0.1), m.hover_input(), 0.2, M::State::Ones(), ws, H);
  counter.stop();
  EXPECT_EQ(counter.all(), 0);
  EXPECT_TRUE(H.allFinite());
  EXPECT_GT(H.cwiseAbs().maxCoeff(), 0.0);
}

// The condenser's structured products rely on the exact form of the RK4 map's Jacobian:
// A = [I diag(a) X; 0 I Y; 0 0 Z] over (position, velocity, attitude). If the model changes so
// that this no longer holds, the condenser silently takes its dense path; this test says so.
TEST(Rk4, StateJacobianHasTheDoubleIntegratorFormExactly) {
  const M m;
  std::mt19937 rng(6);
  for (int substeps : {1, 2}) {
    const Rk4<M> rk(Rk4Settings{substeps});
    for (int trial = 0; trial < 100; ++trial) {
      const auto x = random_state(rng, 1.5);
      const auto u = random_input(rng);
      M::State xn;
      M::StateJacobian A;
      M::InputJacobian B;
      rk.integrate(m, x, u, 0.2, xn, A, B);
      for (int c = 0; c < 6; ++c) {
        for (int r = 0; r < 9; ++r) {
          if (!(c >= 3 && r == c - 3)) {
            ASSERT_EQ(A(r, c), r == c ? 1.0 : 0.0) << r << "," << c;
          }
        }
      }
      for (int i = 0; i < 3; ++i) ASSERT_NEAR(A(i, i + 3), 0.2, 1e-15);
    }
  }
}

// ---- Condenser: the structured path (exploit_structure) against the dense one.
template <int NX, int NU, int NS>
struct CondenserCase {
  using C = TestCondenser<NX, NU, NS>;
  C structured, dense;
  std::vector<Vector<NU>> u;
  explicit CondenserCase(int N) : structured(N), dense(N), u(N) { dense.exploit_structure = false; }

  /// Random data; A in the double-integrator form when `kinematic`, dense otherwise; when
  /// `quadrotor`, A and B are the quadrotor's RK4 linearisation instead. `diagonal_z`: the
  /// kinematic A's Z block diagonal at every node but one (the forms mixed along the horizon).
  void fill(std::mt19937& rng, int N, bool kinematic, bool quadrotor, bool diagonal_z = false) {
    std::normal_distribution<double> nd(0.0, 1.0);
    auto mat = [&](auto& X, double scale) {
      for (int j = 0; j < X.cols(); ++j)
        for (int i = 0; i < X.rows(); ++i) X(i, j) = scale * nd(rng);
    };
    std::vector<Matrix<NX, NX>> A(N);
    std::vector<Matrix<NX, NU>> B(N);
    for (int k = 0; k < N; ++k) {
      if constexpr (NX == 9 && NU == 4) {
        if (quadrotor) {
          const M model;
          const Rk4<M> rk;
          M::State xn;
          rk.integrate(model, random_state(rng, 0.6), random_input(rng), 0.2, xn, A[k], B[k]);
          continue;
        }
      }
      mat(A[k], 0.3);
      A[k].diagonal().array() += 1.0;
      if (kinematic) {
        A[k].leftCols(6).setZero();
        for (int i = 0; i < 6; ++i) A[k](i, i) = 1.0;
        for (int i = 0; i < 3; ++i) A[k](i, i + 3) = 0.2 + 0.01 * nd(rng);
        if constexpr (NX > 6) {
          if (diagonal_z && k != N / 2) {
            const Vector<NX - 6> z = A[k].template bottomRightCorner<NX - 6, NX - 6>().diagonal();
            A[k].template bottomRightCorner<NX - 6, NX - 6>() = z.asDiagonal();
          }
        }
      }
      mat(B[k], 0.5);
    }
    std::uniform_int_distribution<int> extent_of(0, 2);
    for (C* c : {&structured, &dense}) {
      c->A = A;
      c->B = B;
    }
    for (int k = 0; k < N; ++k) {
      Vector<NX> dk;
      mat(dk, 0.1);
      for (C* c : {&structured, &dense}) c->d[k] = dk;
    }
    for (int k = 0; k <= N; ++k) {
      NodeQuadratic<NX, NU> q;
      Matrix<NX + NU, NX + NU> J;
      mat(J, 1.0);
      const Matrix<NX + NU, NX + NU> W = J.transpose() * J + Matrix<NX + NU, NX + NU>::Identity();
      q.Q = W.template topLeftCorner<NX, NX>();
      q.S = W.template bottomLeftCorner<NU, NX>();
      q.R = W.template bottomRightCorner<NU, NU>();
      mat(q.q, 1.0);
      mat(q.r, 1.0);
      PathRows<NX, kTestRows> rows;
      if (k > 0) {
        rows.count = 3;
        for (int r = 0; r < rows.count; ++r) {
          rows.J.row(r).setZero();
          const int e = NX > 6 ? std::array<int, 3>{3, 6, NX}[extent_of(rng)] : NX;
          for (int i = 0; i < e; ++i) rows.J(r, i) = nd(rng);
          rows.g[r] = nd(rng);
          rows.lower[r] = r == 2 ? -kInf : -1.0;
          rows.upper[r] = r == 0 ? kInf : 1.0;
          rows.slack[r] = r < NS ? r : -1;
        }
      }
      for (C* c : {&structured, &dense}) {
        c->quad[k] = q;
        c->rows[k] = rows;
      }
    }
    for (int k = 0; k < N; ++k) mat(u[k], 1.0);
    for (C* c : {&structured, &dense}) {
      c->slack_used.setConstant(true);
      c->du_max.setConstant(0.5);
      c->levenberg_marquardt = 1e-3;
    }
  }

  void compare(const std::string& what) {
    structured.condense(u);
    dense.condense(u);
    ASSERT_EQ(structured.rows_used(), dense.rows_used()) << what;
    ASSERT_EQ(structured.num_active_variables(), dense.num_active_variables()) << what;
    const auto close = [&](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const char* name) {
      const double scale = std::max(1.0, b.cwiseAbs().maxCoeff());
      EXPECT_LE((a - b).cwiseAbs().maxCoeff(), 1e-12 * scale) << what << ": " << name;
      // The same zero pattern: nothing structural is lost or invented.
      EXPECT_EQ((a.array() == 0.0).count(), (b.array() == 0.0).count()) << what << ": " << name;
    };
    close(structured.H, dense.H, "H");
    close(structured.F, dense.F, "F");
    close(structured.C, dense.C, "C");
    close(structured.E, dense.E, "E");
    close(structured.g0, dense.g0, "g0");
    const int m = dense.rows_used();
    close(structured.cl0.head(m).cwiseMax(-1e30), dense.cl0.head(m).cwiseMax(-1e30), "cl0");
    close(structured.cu0.head(m).cwiseMin(1e30), dense.cu0.head(m).cwiseMin(1e30), "cu0");
  }
};

TEST(Condenser, StructuredProductsEqualTheDenseOnes) {
  std::mt19937 rng(7);
  for (int N : {1, 2, 5, 10}) {
    CondenserCase<9, 4, 3> quadrotor(N), kinematic(N), diagonal_z(N), generic(N);
    quadrotor.fill(rng, N, true, true);
    quadrotor.compare(fmt::format("quadrotor RK4, N={}", N));
    kinematic.fill(rng, N, true, false);
    kinematic.compare(fmt::format("random double-integrator A, N={}", N));
    diagonal_z.fill(rng, N, true, false, true);
    diagonal_z.compare(fmt::format("random double-integrator A, diagonal Z but at N/2, N={}", N));
    generic.fill(rng, N, false, false);  // no structure: the dense path, exactly
    generic.compare(fmt::format("random dense A, N={}", N));
    generic.structured.condense(generic.u);
    generic.dense.condense(generic.u);
    EXPECT_EQ(generic.structured.H, generic.dense.H);
    // A model too small for the form (NX <= 6) compiles and takes the dense path.
    CondenserCase<5, 2, 1> small(N);
    small.fill(rng, N, false, false);
    small.compare(fmt::format("NX=5, N={}", N));
  }
}

TEST(Condenser, DetectsTheDoubleIntegratorFormExactly) {
  using C = TestCondenser<9, 4, 3>;
  std::mt19937 rng(8);
  std::normal_distribution<double> nd(0.0, 1.0);
  Matrix<9, 9> A = Matrix<9, 9>::NullaryExpr([&] { return nd(rng); });
  A.leftCols<6>().setZero();
  for (int i = 0; i < 6; ++i) A(i, i) = 1.0;
  for (int i = 0; i < 3; ++i) A(i, i + 3) = 0.2 + nd(rng);
  EXPECT_TRUE(C::has_kinematic_form(A));
  // Any other value in any entry of the first six columns breaks it, however small.
  for (int c = 0; c < 6; ++c) {
    for (int r = 0; r < 9; ++r) {
      Matrix<9, 9> B = A;
      if (c >= 3 && r == c - 3) {
        const double inf = std::numeric_limits<double>::infinity();  // (kInf is a finite 1e20)
        for (double bad : {inf, -inf, std::numeric_limits<double>::quiet_NaN()}) {
          B(r, c) = bad;
          EXPECT_FALSE(C::has_kinematic_form(B)) << "a = " << bad << " at (" << r << ", " << c << ")";
        }
        continue;
      }
      for (double delta : {1e-300, -1e-300, 1e-16, 1.0}) {
        B(r, c) = A(r, c) + delta;
        if (B(r, c) == A(r, c)) B(r, c) = std::nextafter(A(r, c), 2.0);
        EXPECT_FALSE(C::has_kinematic_form(B)) << "+" << delta << " at (" << r << ", " << c << ")";
      }
      B(r, c) = std::numeric_limits<double>::quiet_NaN();
      EXPECT_FALSE(C::has_kinematic_form(B)) << "NaN at (" << r << ", " << c << ")";
    }
  }
  // The quadrotor's RK4 map has it at any state (the structure the condenser relies on).
  const M model;
  const Rk4<M> rk;
  M::State xn;
  Matrix<9, 4> Bq;
  for (int trial = 0; trial < 20; ++trial) {
    rk.integrate(model, random_state(rng, 0.6), random_input(rng), 0.2, xn, A, Bq);
    EXPECT_TRUE(C::has_kinematic_form(A)) << "trial " << trial;
    // Its first-order attitude is decoupled: Z diagonal, which the condenser's products scale by.
    EXPECT_TRUE(C::has_diagonal_z_form(A)) << "trial " << trial;
  }
  // Any entry off Z's diagonal, NaN included, makes Z dense; a kinematic A is needed first.
  for (int r = 6; r < 9; ++r) {
    for (int c = 6; c < 9; ++c) {
      if (r == c) continue;
      for (const double bad : {1e-300, -2.0, std::nan("")}) {
        Matrix<9, 9> B = A;
        B(r, c) = bad;
        EXPECT_TRUE(C::has_kinematic_form(B));
        EXPECT_FALSE(C::has_diagonal_z_form(B)) << bad << " at (" << r << ", " << c << ")";
      }
    }
  }
  Matrix<9, 9> D = A;
  D(3, 0) = 1e-3;
  EXPECT_FALSE(C::has_diagonal_z_form(D));
}

// The condensed QP against its definition, built by brute force: the state trajectory as an
// explicit linear map of dx0 and U (simulating unit inputs), the cost and the rows summed node by
// node. Both the structured and the dense path must give it.
template <int NX, int NU, int NS>
void expect_condensed_qp_matches_definition(TestCondenser<NX, NU, NS>& c, const std::vector<Vector<NU>>& u, int N,
                                            const std::string& what) {
  using Eigen::MatrixXd;
  using Eigen::VectorXd;
  c.condense(u);
  const int nU = NU * N;
  // x_k = Phi_k dx0 + abar_k + Gbar_k U.
  std::vector<MatrixXd> Phi(N + 1), Gbar(N + 1);
  std::vector<VectorXd> abar(N + 1);
  Phi[0] = MatrixXd::Identity(NX, NX);
  Gbar[0] = MatrixXd::Zero(NX, nU);
  abar[0] = VectorXd::Zero(NX);
  for (int k = 0; k < N; ++k) {
    Phi[k + 1] = c.A[k] * Phi[k];
    Gbar[k + 1] = c.A[k] * Gbar[k];
    Gbar[k + 1].middleCols(NU * k, NU) += c.B[k];
    abar[k + 1] = c.A[k] * abar[k] + c.d[k];
  }
  MatrixXd H = MatrixXd::Zero(nU, nU), F = MatrixXd::Zero(nU, NX);
  VectorXd g = VectorXd::Zero(nU);
  for (int k = 0; k <= N; ++k) {
    const auto& q = c.quad[k];
    MatrixXd Ek = MatrixXd::Zero(NU, nU);  // selects u_k (none at N)
    if (k < N) Ek.middleCols(NU * k, NU).setIdentity();
    const MatrixXd Sk = k < N ? MatrixXd(q.S) : MatrixXd::Zero(NU, NX);
    const MatrixXd Rk = k < N ? MatrixXd(q.R) : MatrixXd::Zero(NU, NU);
    const VectorXd rk = k < N ? VectorXd(q.r) : VectorXd::Zero(NU);
    const MatrixXd Qk = q.Q;
    H += Gbar[k].transpose() * Qk * Gbar[k] + Ek.transpose() * Sk * Gbar[k] + Gbar[k].transpose() * Sk.transpose() * Ek +
         Ek.transpose() * Rk * Ek;
    g += Gbar[k].transpose() * (Qk * abar[k] + q.q) + Ek.transpose() * (Sk * abar[k] + rk);
    F += Gbar[k].transpose() * Qk * Phi[k] + Ek.transpose() * Sk * Phi[k];
  }
  H.diagonal().array() += c.levenberg_marquardt;
  const double hs = std::max(1.0, H.cwiseAbs().maxCoeff());
  EXPECT_LE((c.H.topLeftCorner(nU, nU) - H).cwiseAbs().maxCoeff(), 1e-11 * hs) << what << ": H";
  EXPECT_LE((c.g0.head(nU) - g).cwiseAbs().maxCoeff(), 1e-11 * std::max(1.0, g.cwiseAbs().maxCoeff())) << what << ": g0";
  EXPECT_LE((c.F.topRows(nU) - F).cwiseAbs().maxCoeff(), 1e-11 * std::max(1.0, F.cwiseAbs().maxCoeff())) << what << ": F";
  // Path rows, in the condenser's order (node, row, copy).
  int row = 0;
  for (int k = 1; k <= N; ++k) {
    const auto& R = c.rows[k];
    for (int r = 0; r < R.count; ++r) {
      const bool two_sided = R.lower[r] > -kInf && R.upper[r] < kInf;
      const int s = R.slack[r] >= 0 ? c.slack_column(R.slack[r]) : -1;
      const int copies = (s >= 0 && two_sided) ? 2 : 1;
      const Eigen::RowVectorXd Jr = R.J.row(r);
      const Eigen::RowVectorXd crow = Jr * Gbar[k], erow = Jr * Phi[k];
      const double scale = std::max(1.0, crow.cwiseAbs().maxCoeff());
      for (int cp = 0; cp < copies; ++cp, ++row) {
        EXPECT_LE((c.C.row(row).head(nU) - crow).cwiseAbs().maxCoeff(), 1e-11 * scale) << what << ": C row " << row;
        EXPECT_LE((c.E.row(row) - erow).cwiseAbs().maxCoeff(), 1e-11 * std::max(1.0, erow.cwiseAbs().maxCoeff()))
            << what << ": E row " << row;
        const double base = R.g[r] + Jr.dot(abar[k]);
        if (c.cl0[row] > -kInf) {
          EXPECT_NEAR(c.cl0[row], R.lower[r] - base, 1e-11 * std::max(1.0, std::abs(base))) << what;
        }
        if (c.cu0[row] < kInf) {
          EXPECT_NEAR(c.cu0[row], R.upper[r] - base, 1e-11 * std::max(1.0, std::abs(base))) << what;
        }
      }
    }
  }
}

TEST(Condenser, CondensedQpMatchesItsDefinition) {
  std::mt19937 rng(10);
  for (int N : {1, 3, 7}) {
    for (int kind = 0; kind < 4; ++kind) {  // quadrotor, kinematic, dense, kinematic with diagonal Z
      CondenserCase<9, 4, 3> c(N);
      c.fill(rng, N, kind != 2, kind == 0, kind == 3);
      const std::string what = fmt::format("N={} kind={}", N, kind);
      expect_condensed_qp_matches_definition(c.structured, c.u, N, what + " structured");
      expect_condensed_qp_matches_definition(c.dense, c.u, N, what + " dense");
    }
  }
}

// The Riccati factor (form_factor) against the H and F that condense() forms: U U' = H with U
// upper triangular and U Fhat = F, on the structured and the dense path, with a slack in use, one
// not in use and the Levenberg-Marquardt term; forming only the factor gives the same U and
// Fhat, leaves H and F alone, and the same feedback gradient g0 + F dx0 from U Fhat.
template <int NX, int NU, int NS>
void expect_factor_of_hessian(TestCondenser<NX, NU, NS>& c, const std::vector<Vector<NU>>& u, const std::string& what) {
  c.form_hessian = true;
  c.form_factor = true;
  c.condense(u);
  ASSERT_TRUE(c.factor_ok()) << what;
  const Eigen::MatrixXd U = c.U, Fhat = c.Fhat;
  EXPECT_TRUE(U.template triangularView<Eigen::StrictlyLower>().toDenseMatrix().isZero(0.0)) << what;
  const double scale = std::max(1.0, c.H.cwiseAbs().maxCoeff());
  EXPECT_LE((U * U.transpose() - c.H).cwiseAbs().maxCoeff(), 1e-12 * scale) << what;
  EXPECT_GT(U.diagonal().minCoeff(), 0.0) << what;
  const double fscale = std::max(1.0, c.F.cwiseAbs().maxCoeff());
  EXPECT_LE((U * Fhat - c.F).cwiseAbs().maxCoeff(), 1e-12 * fscale) << what << ": U Fhat = F";
  const Vector<NX> dx0 = Vector<NX>::LinSpaced(0.3, -0.2);
  const int m = c.num_rows();
  Eigen::VectorXd g(c.num_variables()), cl(m), cu(m), g_f(c.num_variables()), cl_f(m), cu_f(m);
  c.feedback_vectors(dx0, g_f, cl_f, cu_f);
  const Eigen::MatrixXd H = c.H, F = c.F;
  c.H.setConstant(3.0);
  c.F.setConstant(3.0);
  c.form_hessian = false;
  c.condense(u);
  EXPECT_EQ(c.U, U) << what << ": factor only";
  EXPECT_EQ(c.Fhat, Fhat) << what << ": factor only";
  EXPECT_TRUE((c.H.array() == 3.0).all()) << what << ": H formed although form_hessian is off";
  EXPECT_TRUE((c.F.array() == 3.0).all()) << what << ": F formed although form_hessian is off";
  c.feedback_vectors(dx0, g, cl, cu);
  const double gscale = std::max(1.0, g_f.cwiseAbs().maxCoeff());
  EXPECT_LE((g - g_f).cwiseAbs().maxCoeff(), 1e-12 * gscale) << what << ": g";
  EXPECT_EQ(cl, cl_f) << what;
  EXPECT_EQ(cu, cu_f) << what;
  // In the factor's coordinates: U ghat = g.
  Eigen::VectorXd ghat(c.num_variables());
  cl.setZero();
  cu.setZero();
  c.feedback_vectors_factored(dx0, ghat, cl, cu);
  EXPECT_LE((U * ghat - g_f).cwiseAbs().maxCoeff(), 1e-12 * gscale) << what << ": U ghat";
  EXPECT_EQ(cl, cl_f) << what;
  EXPECT_EQ(cu, cu_f) << what;
  c.H = H;
  c.F = F;
  c.form_hessian = true;
  c.form_factor = false;
}

TEST(Condenser, RiccatiFactorTimesItsTransposeIsTheHessian) {
  std::mt19937 rng(11);
  for (int N : {1, 2, 5, 10, 40}) {
    for (int kind = 0; kind < 4; ++kind) {  // quadrotor, kinematic, dense, kinematic with diagonal Z
      CondenserCase<9, 4, 3> c(N);
      c.fill(rng, N, kind != 2, kind == 0, kind == 3);
      for (auto* cd : {&c.structured, &c.dense}) {
        cd->slack_used[1] = false;
        cd->slack_l2[2] = 0.7;
      }
      const std::string what = fmt::format("N={} kind={}", N, kind);
      expect_factor_of_hessian(c.structured, c.u, what + " structured");
      expect_factor_of_hessian(c.dense, c.u, what + " dense");
      const double scale = std::max(1.0, c.dense.U.cwiseAbs().maxCoeff());
      EXPECT_LE((c.structured.U - c.dense.U).cwiseAbs().maxCoeff(), 1e-12 * scale) << what;
    }
    CondenserCase<5, 2, 1> small(N);
    small.fill(rng, N, false, false);
    expect_factor_of_hessian(small.structured, small.u, fmt::format("NX=5, N={}", N));
  }
}

// Without the initial state's part (form_initial_state_part = false, RtiSolver::solve) the
// QP for dx0 = 0 is bitwise the one with it: H, U, g0, ghat0, C and the bounds; the feedback
// functions give the same vectors for dx0 = 0 and NaN for any other dx0 (never a QP that
// silently ignores it). Switching the part back on forms F, Fhat and E again.
TEST(Condenser, WithoutTheInitialStatePartTheZeroStepQpIsTheSame) {
  std::mt19937 rng(23);
  const int N = 7;
  for (const bool factor : {false, true}) {
    CondenserCase<9, 4, 3> c(N);
    c.fill(rng, N, true, true);
    auto& with = c.structured;
    auto& without = c.dense;  // re-used: structured like `with`, differing in the flag only
    without.exploit_structure = true;
    for (auto* cd : {&with, &without}) {
      cd->form_hessian = !factor;
      cd->form_factor = factor;
    }
    without.form_initial_state_part = false;
    with.condense(c.u);
    without.condense(c.u);
    const std::string what = factor ? "factor" : "hessian";
    if (factor) {
      EXPECT_TRUE(without.U == with.U) << what;
      EXPECT_TRUE(without.ghat0 == with.ghat0) << what;
    } else {
      EXPECT_TRUE(without.H == with.H) << what;
    }
    EXPECT_TRUE(without.g0 == with.g0) << what;
    EXPECT_TRUE(without.C == with.C) << what;
    EXPECT_TRUE(without.cl0 == with.cl0 && without.cu0 == with.cu0) << what;
    const Vector<9> zero = Vector<9>::Zero();
    Eigen::VectorXd g1, cl1, cu1, g2, cl2, cu2;
    const auto feedback = [&](auto& cd, const Vector<9>& dx0, Eigen::VectorXd& g, Eigen::VectorXd& cl,
                              Eigen::VectorXd& cu) {
      if (factor)
        cd.feedback_vectors_factored(dx0, g, cl, cu);
      else
        cd.feedback_vectors(dx0, g, cl, cu);
    };
    feedback(with, zero, g1, cl1, cu1);
    feedback(without, zero, g2, cl2, cu2);
    EXPECT_TRUE(g1 == g2 && cl1 == cl2 && cu1 == cu2) << what;
    Vector<9> dx0 = Vector<9>::Zero();
    dx0[4] = 1e-3;
    feedback(without, dx0, g2, cl2, cu2);
    EXPECT_TRUE(g2.array().isNaN().all()) << what;
    EXPECT_TRUE(cl2.head(without.rows_used()).array().isNaN().all()) << what;
    EXPECT_TRUE(cu2.head(without.rows_used()).array().isNaN().all()) << what;
    // On again: the dx0 products are back and match.
    without.form_initial_state_part = true;
    without.condense(c.u);
    feedback(with, dx0, g1, cl1, cu1);
    feedback(without, dx0, g2, cl2, cu2);
    EXPECT_TRUE(g1 == g2 && cl1 == cl2 && cu1 == cu2) << what;
    EXPECT_TRUE(g2.allFinite()) << what;
  }
}

// fit_storage() keeps only the matrix that is formed (RtiSolver's default: U alone), and a
// flag switched on afterwards still works: condense() sizes that matrix on first use.
TEST(Condenser, FitStorageKeepsOnlyTheFormedMatrix) {
  std::mt19937 rng(14);
  const int N = 6;
  CondenserCase<9, 4, 3> c(N);
  c.fill(rng, N, true, true);
  auto& factor_only = c.structured;
  factor_only.form_hessian = false;
  factor_only.form_factor = true;
  factor_only.fit_storage();
  EXPECT_EQ(factor_only.H.size(), 0);
  const int n = factor_only.num_variables();
  EXPECT_EQ(factor_only.U.rows(), n);
  factor_only.condense(c.u);
  ASSERT_TRUE(factor_only.factor_ok());
  EXPECT_EQ(factor_only.H.size(), 0) << "H formed although form_hessian is off";
  auto& both = c.dense;  // the reference: H and U from one condense()
  both.exploit_structure = true;
  both.form_factor = true;
  both.condense(c.u);
  EXPECT_EQ(factor_only.U, both.U);
  factor_only.form_hessian = true;  // switched on later: sized by condense()
  factor_only.condense(c.u);
  EXPECT_EQ(factor_only.H, both.H);
  factor_only.form_factor = false;
  factor_only.fit_storage();
  EXPECT_EQ(factor_only.U.size(), 0);
  EXPECT_EQ(factor_only.H, both.H);
}

// A stage whose reduced Hessian R + B' Pr B is not positive definite: factor_ok() is false and
// the diagonal shows it (0, so that DenseQp says not_convex; NaN for NaN data: invalid_input).
TEST(Condenser, RiccatiFactorFlagsANonConvexOrNonFiniteStage) {
  std::mt19937 rng(12);
  const int N = 5;
  for (bool nan : {false, true}) {
    CondenserCase<9, 4, 3> c(N);
    c.fill(rng, N, true, true);
    c.structured.form_factor = true;
    c.structured.condense(c.u);
    ASSERT_TRUE(c.structured.factor_ok());
    if (nan)
      c.structured.quad[2].R(1, 1) = std::numeric_limits<double>::quiet_NaN();
    else
      c.structured.quad[2].R -= 1e6 * Matrix<4, 4>::Identity();
    c.structured.form_hessian = false;
    c.structured.condense(c.u);
    EXPECT_FALSE(c.structured.factor_ok()) << nan;
    // No gradient from a factor that failed: NaN, which the QP rejects (never a stale one).
    const int n = c.structured.num_variables(), m = c.structured.num_rows();
    Eigen::VectorXd g(n), cl(m), cu(m);
    c.structured.feedback_vectors(Vector<9>::Zero(), g, cl, cu);
    EXPECT_TRUE(g.array().isNaN().all()) << nan;
    c.structured.feedback_vectors_factored(Vector<9>::Zero(), g, cl, cu);
    EXPECT_TRUE(g.array().isNaN().all()) << nan;
    const Eigen::VectorXd d = c.structured.U.diagonal().segment(8, 4);
    if (nan)
      EXPECT_TRUE(d.array().isNaN().any()) << d.transpose();
    else
      EXPECT_TRUE((d.array() == 0.0).any()) << d.transpose();
  }
}

// Convexification (solvers/convexification.hpp): the stage changes make the factor positive
// definite, leave data without inputs at a bound alone, and add to H's diagonal at exactly the
// inputs at a bound, so that the QP with them held has the same step.
TEST(Condenser, ConvexifiedInputsChangeOnlyTheBoundDiagonalAndGiveAPositiveDefiniteFactor) {
  std::mt19937 rng(31);
  const int N = 6;
  CondenserCase<9, 4, 3> c(N);
  c.fill(rng, N, true, true);
  auto& cd = c.structured;
  cd.form_factor = true;
  cd.condense(c.u);
  ASSERT_TRUE(cd.factor_ok());
  const auto untouched = cd.quad;
  EXPECT_EQ(cd.convexify_inputs(1e-8, 10.0), 0) << "positive definite data was changed";
  for (int k = 0; k <= N; ++k) EXPECT_TRUE(cd.quad[k].R == untouched[k].R) << k;
  // Input 3 made strongly indefinite at nodes 1..3, and held at a bound there.
  for (int k = 1; k <= 3; ++k) cd.quad[k].R(3, 3) -= 1e3;
  cd.condense(c.u);
  const Eigen::MatrixXd H0 = cd.H.topLeftCorner(cd.num_inputs(), cd.num_inputs());
  ASSERT_FALSE(cd.factor_ok());
  std::vector<double> at_bound(static_cast<std::size_t>(4 * N), 0.0);
  for (int k = 1; k <= 3; ++k) at_bound[static_cast<std::size_t>(4 * k + 3)] = 1.0;
  const auto before = cd.quad;
  EXPECT_EQ(cd.convexify_inputs(1e-8, 10.0, at_bound), 3);
  for (int k = 0; k <= N; ++k) {
    EXPECT_TRUE(cd.quad[k].Q == before[k].Q && cd.quad[k].S == before[k].S) << "node " << k;
    const Matrix<4, 4> dR = cd.quad[k].R - before[k].R;
    const Matrix<4, 4> expected = (k >= 1 && k <= 3 ? 1.0 : 0.0) * dR(3, 3) * Vector<4>::Unit(3) * Vector<4>::Unit(3).transpose();
    EXPECT_TRUE(dR == expected) << "node " << k << ":\n" << dR;
    if (k >= 1 && k <= 3) {
      EXPECT_GT(dR(3, 3), 1e3) << k;
    }
  }
  cd.recondense_quadratic();
  EXPECT_TRUE(cd.factor_ok());
  // H changes on the bound inputs' diagonal alone: the QP with them held keeps H_ff, H_fb, g.
  Eigen::MatrixXd dH = cd.H.topLeftCorner(cd.num_inputs(), cd.num_inputs()) - H0;
  for (int k = 1; k <= 3; ++k) dH(4 * k + 3, 4 * k + 3) = 0.0;
  EXPECT_LE(dH.cwiseAbs().maxCoeff(), 1e-9 * H0.cwiseAbs().maxCoeff());
}

TEST(Condenser, ConvexifyingRefusesAnIndefiniteFreeBlock) {
  // Negative curvature on inputs that are not at a bound is left to the caller (Gauss-Newton):
  // -1, whether or not other inputs of the stage are at a bound; and -1 on non-finite data.
  std::mt19937 rng(32);
  const int N = 5;
  for (bool other_bound : {false, true}) {
    CondenserCase<9, 4, 3> c(N);
    c.fill(rng, N, true, true);
    auto& cd = c.structured;
    cd.quad[2].R -= 50.0 * Matrix<4, 4>::Identity();
    std::vector<double> at_bound(static_cast<std::size_t>(4 * N), 0.0);
    if (other_bound) at_bound[4 * 2 + 3] = 1.0;
    EXPECT_EQ(cd.convexify_inputs(1e-8, 10.0, at_bound), -1) << other_bound;
  }
  CondenserCase<9, 4, 3> c(N);
  c.fill(rng, N, true, true);
  c.structured.quad[1].R(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(c.structured.convexify_inputs(1e-8, 10.0), -1);
}

TEST(Condenser, ConvexifiedActiveRowAddsItsSquaredSensitivityToH) {
  // Q_k += w J_r' J_r condenses to H += w C_r' C_r on the inputs (C_r: the row's QP row).
  std::mt19937 rng(33);
  const int N = 5;
  CondenserCase<9, 4, 3> c(N);
  c.fill(rng, N, true, true);
  auto& cd = c.structured;
  cd.condense(c.u);
  const int nU = cd.num_inputs();
  const Eigen::MatrixXd H0 = cd.H.topLeftCorner(nU, nU);
  std::vector<std::array<double, kTestRows>> y(static_cast<std::size_t>(N + 1));
  for (auto& yk : y) yk.fill(0.0);
  const int node = 3, row = 1;
  y[node][row] = 2.5;
  const Matrix<9, 9> Q0 = cd.quad[node].Q;
  ASSERT_TRUE(cd.convexify_active_rows(0.7, y));
  const double w = 0.7 * std::max(1.0, Q0.cwiseAbs().maxCoeff()) / cd.rows[node].J.row(row).squaredNorm();
  EXPECT_LE((cd.quad[node].Q - Q0 - w * cd.rows[node].J.row(row).transpose() * cd.rows[node].J.row(row)).cwiseAbs().maxCoeff(), 1e-12 * w);
  cd.recondense_quadratic();
  int qp_row = -1;
  for (int i = 0; i < cd.rows_used(); ++i)
    if (cd.row_node(i) == node && cd.row_index(i) == row) qp_row = i;
  ASSERT_GE(qp_row, 0);
  const Eigen::RowVectorXd Cr = cd.C.row(qp_row).head(nU);
  const Eigen::MatrixXd expected = w * Cr.transpose() * Cr;
  EXPECT_LE((cd.H.topLeftCorner(nU, nU) - H0 - expected).cwiseAbs().maxCoeff(), 1e-9 * expected.cwiseAbs().maxCoeff());
  for (auto& yk : y) yk.fill(0.0);
  EXPECT_FALSE(cd.convexify_active_rows(0.7, y)) << "no active row, nothing to add";
}

// A condenser reused with fewer path rows (and no rate rows) clears what the last call left:
// the same output as a fresh one, bit for bit.
TEST(Condenser, ReuseWithFewerRowsEqualsAFreshCondenser) {
  std::mt19937 rng(9);
  const int N = 6;
  CondenserCase<9, 4, 3> c(N);
  c.fill(rng, N, true, true);
  c.structured.condense(c.u);
  for (int k = 1; k <= N; ++k) c.structured.rows[k].count = k % 2;
  c.structured.du_max.setConstant(kInf);
  c.structured.condense(c.u);
  TestCondenser<9, 4, 3> fresh(N);
  fresh.A = c.structured.A;
  fresh.B = c.structured.B;
  fresh.d = c.structured.d;
  fresh.quad = c.structured.quad;
  fresh.rows = c.structured.rows;
  fresh.slack_used = c.structured.slack_used;
  fresh.du_max = c.structured.du_max;
  fresh.levenberg_marquardt = c.structured.levenberg_marquardt;
  fresh.condense(c.u);
  ASSERT_EQ(fresh.rows_used(), c.structured.rows_used());
  EXPECT_EQ(fresh.C, c.structured.C);
  EXPECT_EQ(fresh.E, c.structured.E);
  EXPECT_EQ(fresh.cl0, c.structured.cl0);
  EXPECT_EQ(fresh.cu0, c.structured.cu0);
  EXPECT_EQ(fresh.H, c.structured.H);
  EXPECT_EQ(fresh.g0, c.structured.g0);
}

// recondense_quadratic() after new node models on the same linearisation (RtiSolver's
// Gauss-Newton fallback) gives bitwise what a full condensation of those models gives.
TEST(Condenser, RecondensingNewNodeModelsEqualsAFullCondensation) {
  std::mt19937 rng(31);
  const int N = 7;
  for (const bool factor : {false, true}) {
    for (const bool x0_part : {true, false}) {
      CondenserCase<9, 4, 3> c(N);
      c.fill(rng, N, true, true);
      auto& again = c.structured;
      auto& full = c.dense;  // re-used: structured like `again`
      full.exploit_structure = true;
      for (auto* cd : {&again, &full}) {
        cd->form_hessian = !factor;
        cd->form_factor = factor;
        cd->form_initial_state_part = x0_part;
      }
      again.condense(c.u);
      const Eigen::VectorXd g0_first = again.g0;
      // New node models: another positive definite Hessian and gradient per node.
      CondenserCase<9, 4, 3> other(N);
      other.fill(rng, N, true, true);
      again.quad = other.structured.quad;
      full.quad = other.structured.quad;
      again.recondense_quadratic();
      full.condense(c.u);
      const std::string what = fmt::format("factor {} x0 part {}", factor, x0_part);
      if (factor) {
        EXPECT_TRUE(again.U == full.U) << what;
        EXPECT_TRUE(again.ghat0 == full.ghat0) << what;
        if (x0_part) {
          EXPECT_TRUE(again.Fhat == full.Fhat) << what;
        }
      } else {
        EXPECT_TRUE(again.H == full.H) << what;
        if (x0_part) {
          EXPECT_TRUE(again.F == full.F) << what;
        }
      }
      EXPECT_TRUE(again.g0 == full.g0) << what;
      ASSERT_EQ(again.rows_used(), full.rows_used()) << what;
      EXPECT_TRUE(again.C == full.C) << what;
      EXPECT_TRUE(again.E == full.E) << what;
      EXPECT_TRUE(again.cl0 == full.cl0 && again.cu0 == full.cu0) << what;
      EXPECT_FALSE(again.g0 == g0_first) << what;  // the models did change
    }
  }
}

// multiplier_gradient() on a new linearisation, before condensing it: g0 + C' y of the QP that
// condense() then forms, with y the multipliers of the last condense()'s rows (RtiSolver::solve's
// convergence test). With and without rate rows and a slack out of use; a node that lost a
// row with a multiplier gives +inf (the layout no longer fits y).
TEST(Condenser, MultiplierGradientEqualsTheCondensedOne) {
  std::mt19937 rng(41);
  const int N = 7;
  for (const bool rates : {true, false}) {
    for (const bool all_slacks : {true, false}) {
      CondenserCase<9, 4, 3> c(N), next(N);
      c.fill(rng, N, true, true);
      next.fill(rng, N, true, true);
      auto& cd = c.structured;
      cd.form_hessian = false;
      cd.form_factor = true;
      if (!rates) cd.du_max.setConstant(kInf);
      if (!all_slacks) cd.slack_used[1] = false;
      cd.condense(c.u);
      std::uniform_real_distribution<double> ud(-1.0, 1.0);
      Eigen::VectorXd y = Eigen::VectorXd::Zero(cd.num_rows());
      for (int row = 0; row < cd.rows_used(); ++row)
        if (row % 3 != 1) y[row] = ud(rng);  // some rows inactive
      // The next linearisation: new sensitivities, defects, models and row Jacobians, the
      // same layout.
      cd.A = next.structured.A;
      cd.B = next.structured.B;
      cd.d = next.structured.d;
      cd.quad = next.structured.quad;
      for (int k = 1; k <= N; ++k) {
        cd.rows[k].J = next.structured.rows[k].J;
        cd.rows[k].g = next.structured.rows[k].g;
      }
      Eigen::VectorXd adjoint(cd.num_variables());
      cd.multiplier_gradient(y, adjoint);
      cd.condense(c.u);
      const int na = cd.num_active_variables();
      const Eigen::VectorXd condensed =
          cd.g0.head(na) + cd.C.topLeftCorner(cd.rows_used(), na).transpose() * y.head(cd.rows_used());
      const std::string what = fmt::format("rates {} all slacks {}", rates, all_slacks);
      ASSERT_EQ(na, all_slacks ? 4 * N + 3 : 4 * N + 2) << what;
      const double scale = condensed.cwiseAbs().maxCoeff();
      EXPECT_LE((adjoint.head(na) - condensed).cwiseAbs().maxCoeff(), 1e-12 * scale) << what;
      EXPECT_GT(scale, 1.0) << what;
      // The rows' share is in: without y the result is g0 alone.
      EXPECT_GT((condensed - cd.g0.head(na)).cwiseAbs().maxCoeff(), 1e-3 * scale) << what;
      // Allocation-free.
      sightline_test::AllocationCounter counter;
      cd.multiplier_gradient(y, adjoint);
      counter.stop();
      EXPECT_EQ(counter.all(), 0) << what;
      // A node with fewer rows than the multipliers': +inf, not a sum over the wrong rows.
      cd.rows[N].count = 0;
      cd.multiplier_gradient(y, adjoint);
      EXPECT_TRUE((adjoint.head(na).array() == kInf).all()) << what;
    }
  }
}

TEST(Condenser, DoesNotAllocate) {
  std::mt19937 rng(8);
  CondenserCase<9, 4, 3> c(10);
  c.fill(rng, 10, true, true);
  c.structured.condense(c.u);
  sightline_test::AllocationCounter counter;
  c.structured.condense(c.u);
  counter.stop();
  EXPECT_EQ(counter.all(), 0);
  // The factor alone (RtiSolver's default), and the feedback gradient from it.
  auto& f = c.structured;
  f.form_hessian = false;
  f.form_factor = true;
  f.fit_storage();
  f.condense(c.u);
  Eigen::VectorXd g(f.num_variables()), cl(f.num_rows()), cu(f.num_rows());
  sightline_test::AllocationCounter factor_counter;
  f.condense(c.u);
  f.feedback_vectors(Vector<9>::Constant(0.1), g, cl, cu);
  f.feedback_vectors_factored(Vector<9>::Constant(0.1), g, cl, cu);
  factor_counter.stop();
  EXPECT_EQ(factor_counter.all(), 0);
}

// Rk4 propagates only the columns of A after a model's ignored_leading_states. Two small
// models, each with and without the declaration: one where x0 indeed does not enter f (the
// results must agree with the full propagation), one that declares it wrongly (the stage check
// must fall back to the full propagation, so the results agree as well).
template <bool kDeclares, bool kDependsOnX0>
struct OscillatorModel {
  static constexpr int nx = 3;
  static constexpr int nu = 1;
  using State = Vector<nx>;
  using Input = Vector<nu>;
  using StateJacobian = Matrix<nx, nx>;
  using InputJacobian = Matrix<nx, nu>;
  void dynamics(const State& x, const Input& u, State& xdot) const {
    xdot[0] = x[1];
    xdot[1] = std::sin(x[2]) * u[0] - (kDependsOnX0 ? 0.3 * x[0] : 0.0);
    xdot[2] = u[0] - x[2] * x[1];
  }
  void dynamics(const State& x, const Input& u, State& xdot, StateJacobian& A, InputJacobian& B) const {
    dynamics(x, u, xdot);
    A << 0.0, 1.0, 0.0,                                    //
        kDependsOnX0 ? -0.3 : 0.0, 0.0, std::cos(x[2]) * u[0],  //
        0.0, -x[2], -x[1];
    B << 0.0, std::sin(x[2]), 1.0;
  }
};
template <bool kDependsOnX0>
struct DeclaringOscillator : OscillatorModel<true, kDependsOnX0> {
  static constexpr int ignored_leading_states = 1;
};

template <class Declared, class Plain>
void expect_same_sensitivities(double tolerance) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> ud(-1.0, 1.0);
  for (int substeps : {1, 3}) {
    const Rk4<Declared> rd(Rk4Settings{substeps});
    const Rk4<Plain> rp(Rk4Settings{substeps});
    for (int trial = 0; trial < 20; ++trial) {
      const Vector<3> x(ud(rng), ud(rng), ud(rng));
      const Vector<1> u(ud(rng));
      Vector<3> xd, xp;
      Matrix<3, 3> Ad, Ap;
      Matrix<3, 1> Bd, Bp;
      rd.integrate(Declared{}, x, u, 0.2, xd, Ad, Bd);
      rp.integrate(Plain{}, x, u, 0.2, xp, Ap, Bp);
      EXPECT_EQ(xd, xp);
      EXPECT_LE((Ad - Ap).cwiseAbs().maxCoeff(), tolerance) << substeps;
      EXPECT_LE((Bd - Bp).cwiseAbs().maxCoeff(), tolerance) << substeps;
      EXPECT_EQ(Ad.col(0), Ap.col(0));
    }
  }
}

TEST(Rk4, IgnoredLeadingStatesGiveTheFullSensitivities) {
  expect_same_sensitivities<DeclaringOscillator<false>, OscillatorModel<false, false>>(1e-15);
  // Declared wrongly: the stage check takes the full propagation, the very same numbers.
  expect_same_sensitivities<DeclaringOscillator<true>, OscillatorModel<false, true>>(0.0);
}

TEST(QuadrotorParams, RejectsBadValuesNamingTheField) {
  auto expect_field = [](QuadrotorParams p, const char* field) {
    try {
      const M m(p);
      FAIL() << "accepted " << field;
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  QuadrotorParams p;
  p.tau_roll = -0.1;
  expect_field(p, "tau_roll");
  p = {};
  p.tau_pitch = 0.0;
  expect_field(p, "tau_pitch");
  p = {};
  p.k_roll = std::nan("");
  expect_field(p, "k_roll");
  p = {};
  p.k_pitch = 0.0;
  expect_field(p, "k_pitch");
  p = {};
  p.gravity = std::numeric_limits<double>::infinity();
  expect_field(p, "gravity");
  EXPECT_THROW(Rk4<M>(Rk4Settings{0}), InvalidArgument);
}

}  // namespace
}  // namespace sightline
