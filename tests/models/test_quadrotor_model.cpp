#include "support/allocation_counter.hpp"  // first: before anything includes Eigen

#include <gtest/gtest.h>

#include <random>

#include "sightline/diff/derivative_checker.hpp"
#include "sightline/models/quadrotor_model.hpp"
#include "sightline/models/rk4.hpp"

namespace sightline {
namespace {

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
  EXPECT_EQ(counter.eigen() + counter.news(), 0);
  EXPECT_TRUE(xn.allFinite());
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
