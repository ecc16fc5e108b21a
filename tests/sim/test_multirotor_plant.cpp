#include "support/allocation_counter.hpp"  // first: before anything includes Eigen

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/sim/multirotor_plant.hpp"

namespace {

using sightline_test::AllocationCounter;
using sightline_test::g_eigen_assert_failures;
double* volatile g_escape = nullptr;

using sightline::InvalidArgument;
using sightline::kGravity;
using sightline::kNumRotors;
using sightline::MultirotorParams;
using sightline::MultirotorPlant;
using sightline::MultirotorState;
using sightline::RotorSpeeds;
using sightline::Vector3;

constexpr double kDt = 1e-3;  // 1 kHz, the plant's default substep

void hold(MultirotorPlant& plant, const RotorSpeeds& cmd, double duration, double dt = kDt) {
  const int n = static_cast<int>(std::lround(duration / dt));
  for (int k = 0; k < n; ++k) plant.step(cmd, dt);
}

// State whose rotors already spin at `speeds`, so that no motor lag is involved.
MultirotorState spinning(const MultirotorPlant& plant, const RotorSpeeds& speeds) {
  MultirotorState s = plant.hover_state(Vector3(0.0, 0.0, 5.0));
  s.rotor_speeds = speeds;
  return s;
}

Vector3 angular_momentum_world(const MultirotorPlant& plant) {
  return plant.rotation() * plant.params().inertia.cwiseProduct(plant.body_rates());
}
double kinetic_energy_rotation(const MultirotorPlant& plant) {
  const Vector3& w = plant.body_rates();
  return 0.5 * w.dot(plant.params().inertia.cwiseProduct(w));
}

// ---- (a) hover at trim ----
TEST(MultirotorPlant, HoversWithoutDriftAtTrimRotorSpeeds) {
  MultirotorPlant plant;
  const Vector3 p0(1.0, -2.0, 3.0);
  plant.reset(plant.hover_state(p0, 0.7));
  const RotorSpeeds trim = RotorSpeeds::Constant(plant.params().hover_rotor_speed());
  EXPECT_NEAR(plant.thrust(), plant.params().mass * kGravity, 1e-12 * plant.thrust());
  hold(plant, trim, 10.0);
  EXPECT_NEAR(plant.time(), 10.0, 1e-9);
  EXPECT_LT((plant.position() - p0).norm(), 1e-3);
  EXPECT_LT(plant.velocity().norm(), 1e-6);
  const Vector3 euler = plant.euler_zyx();
  EXPECT_NEAR(euler(0), 0.0, 1e-9);
  EXPECT_NEAR(euler(1), 0.0, 1e-9);
  EXPECT_NEAR(euler(2), 0.7, 1e-9);
  EXPECT_LT(plant.body_rates().norm(), 1e-9);
  EXPECT_LT(plant.body_torque().norm(), 1e-9);
}

// ---- (b) free fall ----
TEST(MultirotorPlant, FreeFallsAtGWithRotorsOff) {
  MultirotorPlant plant;
  MultirotorState s;
  s.position = Vector3(0.5, 0.5, 20.0);
  s.attitude = sightline::quaternion_from_euler_zyx(0.3, -0.2, 1.0);  // attitude is irrelevant without thrust
  plant.reset(s);
  const double t = 1.5;
  hold(plant, RotorSpeeds::Zero(), t);
  EXPECT_LT((plant.velocity() - Vector3(0.0, 0.0, -kGravity * t)).norm(), 1e-10);
  EXPECT_LT((plant.position() - (s.position + Vector3(0.0, 0.0, -0.5 * kGravity * t * t))).norm(), 1e-10);
  EXPECT_LT(plant.attitude().angularDistance(s.attitude), 1e-12);
  EXPECT_EQ(plant.thrust(), 0.0);
  // No contact model: it keeps falling through the ground and only reports it.
  hold(plant, RotorSpeeds::Zero(), 1.0);
  EXPECT_TRUE(plant.below_ground());
  EXPECT_LT(plant.velocity().z(), -kGravity * 2.4);
}

// ---- (c) torques from the rotor geometry and spin directions ----
TEST(MultirotorPlant, UnbalancedDragSpinsTheBodyAgainstTheFasterRotors) {
  MultirotorPlant plant;
  const MultirotorParams& v = plant.params();
  const double w0 = v.hover_rotor_speed();
  // Odd rotors spin clockwise seen from above; their drag reaction turns the body
  // counter-clockwise (+z). The three sit 120 deg apart, so they give no roll/pitch torque.
  RotorSpeeds w;
  for (int i = 0; i < kNumRotors; ++i) w(i) = (i % 2 == 1 ? 1.2 : 0.8) * w0;
  plant.reset(spinning(plant, w));
  const double f_cw = v.thrust_constant * (1.2 * w0) * (1.2 * w0);
  const double f_ccw = v.thrust_constant * (0.8 * w0) * (0.8 * w0);
  const double tau_z = 3.0 * v.moment_constant * (f_cw - f_ccw);
  EXPECT_NEAR(plant.body_torque().z(), tau_z, 1e-12);
  const double t = 0.2;
  hold(plant, w, t);
  EXPECT_GT(plant.body_rates().z(), 0.0);
  EXPECT_NEAR(plant.body_rates().z(), tau_z / v.inertia.z() * t, 1e-9);
  EXPECT_GT(plant.euler_zyx()(2), 0.0);
  EXPECT_LT(plant.body_rates().head<2>().norm(), 1e-9);
}

TEST(MultirotorPlant, ThrustArmsRollAndPitchTheRightWay) {
  MultirotorPlant plant;
  const double w0 = plant.params().hover_rotor_speed();
  struct Case {
    std::vector<int> faster;
    int axis;
    double sign;
  };
  // Rotor 1 is at +90 deg (+y): lifting that side is a positive roll. Rotors 0 and 5
  // are the front pair (+x): lifting the nose is a negative pitch (z up, R = Rz Ry Rx).
  const std::vector<Case> cases = {{{1}, 0, +1.0}, {{4}, 0, -1.0}, {{0, 5}, 1, -1.0}, {{2, 3}, 1, +1.0}};
  for (const Case& c : cases) {
    RotorSpeeds w = RotorSpeeds::Constant(w0);
    for (int i : c.faster) w(i) *= 1.05;
    plant.reset(spinning(plant, w));
    hold(plant, w, 0.05);
    const Vector3 euler = plant.euler_zyx();
    EXPECT_GT(c.sign * euler(c.axis), 1e-4) << "rotors " << c.faster[0] << " axis " << c.axis;
    EXPECT_GT(c.sign * plant.body_torque()(c.axis), 0.0);
  }
}

// ---- (d) torque-free rigid body ----
TEST(MultirotorPlant, TorqueFreeRotationAboutPrincipalAxesIsSteady) {
  MultirotorPlant plant;
  for (int axis = 0; axis < 3; ++axis) {
    MultirotorState s;
    s.position = Vector3(0.0, 0.0, 100.0);
    s.body_rates = 2.0 * Vector3::Unit(axis);
    plant.reset(s);
    double max_norm_error = 0.0;
    for (int k = 0; k < 5000; ++k) {
      plant.step(RotorSpeeds::Zero(), kDt);
      max_norm_error = std::max(max_norm_error, std::abs(plant.attitude().norm() - 1.0));
    }
    EXPECT_LT((plant.body_rates() - s.body_rates).norm(), 1e-10) << "axis " << axis;
    EXPECT_LT(max_norm_error, 1e-12);
    // Rotated by |omega| t about that axis.
    const Eigen::AngleAxisd expected(2.0 * 5.0, Vector3::Unit(axis));
    EXPECT_LT(plant.attitude().angularDistance(Eigen::Quaterniond(expected)), 1e-8) << "axis " << axis;
  }
}

TEST(MultirotorPlant, TorqueFreeTumblingConservesEnergyAndAngularMomentum) {
  MultirotorPlant plant;
  MultirotorState s;
  s.body_rates = Vector3(1.0, -0.5, 2.0);
  plant.reset(s);
  const double e0 = kinetic_energy_rotation(plant);
  const Vector3 h0 = angular_momentum_world(plant);
  hold(plant, RotorSpeeds::Zero(), 5.0);
  EXPECT_GT((plant.body_rates() - s.body_rates).norm(), 1e-2);  // it does tumble
  EXPECT_NEAR(kinetic_energy_rotation(plant), e0, 1e-9 * e0);
  EXPECT_LT((angular_momentum_world(plant) - h0).norm(), 1e-9 * h0.norm());
  EXPECT_NEAR(plant.attitude().norm(), 1.0, 1e-12);
}

TEST(MultirotorPlant, QuaternionStaysUnitWhenSpinningFast) {
  // RK4 alone shrinks |q| by about (h w / 2)^6 / 72 per step (~1e-8 here): the plant must renormalise.
  MultirotorPlant plant;
  MultirotorState s;
  s.body_rates = Vector3(0.0, 0.0, 40.0);
  plant.reset(s);
  double max_norm_error = 0.0;
  for (int k = 0; k < 10000; ++k) {
    plant.step(RotorSpeeds::Zero(), kDt);
    max_norm_error = std::max(max_norm_error, std::abs(plant.attitude().norm() - 1.0));
  }
  EXPECT_LT(max_norm_error, 1e-12);
}

// ---- motor lag ----
TEST(MultirotorPlant, RotorSpeedsLagWithAsymmetricTimeConstants) {
  MultirotorPlant plant;
  const MultirotorParams& v = plant.params();
  plant.reset(spinning(plant, RotorSpeeds::Constant(400.0)));
  plant.step(RotorSpeeds::Constant(600.0), v.motor_time_constant_up);
  const double up = 600.0 - 200.0 * std::exp(-1.0);
  EXPECT_LT((plant.rotor_speeds().array() - up).abs().maxCoeff(), 1e-3 * up);

  plant.reset(spinning(plant, RotorSpeeds::Constant(600.0)));
  plant.step(RotorSpeeds::Constant(400.0), v.motor_time_constant_down);
  const double down = 400.0 + 200.0 * std::exp(-1.0);
  EXPECT_LT((plant.rotor_speeds().array() - down).abs().maxCoeff(), 1e-3 * down);
}

TEST(MultirotorPlant, RotorCommandsAreClampedToTheirRange) {
  MultirotorPlant plant;
  const double w_max = plant.params().max_rotor_speed;
  RotorSpeeds cmd;
  cmd << 5000.0, -300.0, 5000.0, -300.0, 1e9, -1e9;
  double highest = 0.0, lowest = w_max;
  for (int k = 0; k < 500; ++k) {
    plant.step(cmd, kDt);
    highest = std::max(highest, plant.rotor_speeds().maxCoeff());
    lowest = std::min(lowest, plant.rotor_speeds().minCoeff());
  }
  EXPECT_LE(highest, w_max);
  EXPECT_GE(lowest, 0.0);
  EXPECT_NEAR(plant.rotor_speeds()(0), w_max, 1e-3 * w_max);
  EXPECT_NEAR(plant.rotor_speeds()(1), 0.0, 1e-3 * w_max);
}

// ---- integrator ----
TEST(MultirotorPlant, OneLongStepEqualsItsSubstepsTakenOneByOne) {
  MultirotorPlant a, b;
  RotorSpeeds cmd;
  cmd << 500.0, 520.0, 480.0, 510.0, 530.0, 470.0;
  a.step(cmd, 10 * kDt);
  for (int k = 0; k < 10; ++k) b.step(cmd, kDt);
  EXPECT_LT((a.position() - b.position()).norm(), 1e-14);
  EXPECT_LT((a.body_rates() - b.body_rates()).norm(), 1e-12);
  EXPECT_LT((a.rotor_speeds() - b.rotor_speeds()).norm(), 1e-9);
  EXPECT_LT(a.attitude().angularDistance(b.attitude()), 1e-14);
}

TEST(MultirotorPlant, Rk4ErrorShrinksWithTheFourthPowerOfTheSubstep) {
  // Tumbling, thrusting, with the rotors still spinning up and down.
  RotorSpeeds cmd;
  cmd << 700.0, 300.0, 650.0, 350.0, 600.0, 400.0;
  MultirotorState s;
  s.body_rates = Vector3(1.0, -2.0, 0.5);
  s.rotor_speeds.setConstant(500.0);
  std::vector<Eigen::Matrix<double, 19, 1>> finals;
  for (double h : {4e-3, 2e-3, 1e-3}) {
    MultirotorPlant plant({}, h);
    plant.reset(s);
    hold(plant, cmd, 0.4, 8e-3);
    Eigen::Matrix<double, 19, 1> x;
    x << plant.position(), plant.velocity(), plant.attitude().coeffs(), plant.body_rates(), plant.rotor_speeds() / 100.0;
    finals.push_back(x);
  }
  const double e1 = (finals[0] - finals[1]).norm(), e2 = (finals[1] - finals[2]).norm();
  ASSERT_GT(e2, 0.0);
  EXPECT_GT(e1 / e2, 11.0);  // 16 for an exact fourth-order method
  EXPECT_LT(e1 / e2, 21.0);
}

TEST(MultirotorPlant, ReportedThrustIsTheAverageOverTheStep) {
  MultirotorPlant plant;
  const MultirotorParams& v = plant.params();
  plant.reset(spinning(plant, RotorSpeeds::Constant(400.0)));
  plant.step(RotorSpeeds::Constant(400.0), kDt);
  EXPECT_NEAR(plant.thrust(), kNumRotors * v.thrust_constant * 400.0 * 400.0, 1e-9);
  // Spinning up: the average lies between the thrusts at the start and the end of the step.
  const double f_start = plant.thrust();
  plant.step(RotorSpeeds::Constant(800.0), 0.01);
  const double f_end = kNumRotors * v.thrust_constant * plant.rotor_speeds().cwiseAbs2().mean();
  EXPECT_GT(plant.thrust(), f_start);
  EXPECT_LT(plant.thrust(), f_end);
}

// ---- Euler helpers ----
TEST(MultirotorPlant, EulerZyxRoundTrips) {
  for (double roll : {-2.5, -0.4, 0.0, 0.3, 3.0})
    for (double pitch : {-1.4, -0.2, 0.0, 0.45, 1.2})
      for (double yaw : {-3.0, -0.7, 0.0, 1.1, 2.9}) {
        const Eigen::Quaterniond q = sightline::quaternion_from_euler_zyx(roll, pitch, yaw);
        const Vector3 e = sightline::euler_zyx_from_quaternion(q);
        EXPECT_LT((e - Vector3(roll, pitch, yaw)).norm(), 1e-9) << roll << " " << pitch << " " << yaw;
        // R_WB = Rz(yaw) Ry(pitch) Rx(roll), checked on the body z axis (the thrust direction).
        const Vector3 z_b = q * Vector3::UnitZ();
        const Vector3 expected(std::cos(yaw) * std::sin(pitch) * std::cos(roll) + std::sin(yaw) * std::sin(roll),
                               std::sin(yaw) * std::sin(pitch) * std::cos(roll) - std::cos(yaw) * std::sin(roll),
                               std::cos(pitch) * std::cos(roll));
        EXPECT_LT((z_b - expected).norm(), 1e-12);
      }
}

// ---- (i) validation ----
TEST(MultirotorPlant, BadParametersNameTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<std::pair<std::string, std::function<void(MultirotorParams&)>>> cases = {
      {"MultirotorParams.mass", [](MultirotorParams& p) { p.mass = 0.0; }},
      {"MultirotorParams.mass", [&](MultirotorParams& p) { p.mass = nan; }},
      {"MultirotorParams.inertia[1]", [](MultirotorParams& p) { p.inertia.y() = -0.01; }},
      {"MultirotorParams.inertia[2]", [&](MultirotorParams& p) { p.inertia.z() = nan; }},
      {"MultirotorParams.arm_length", [](MultirotorParams& p) { p.arm_length = 0.0; }},
      {"MultirotorParams.rotor0_angle", [](MultirotorParams& p) { p.rotor0_angle = std::numeric_limits<double>::infinity(); }},
      {"MultirotorParams.thrust_constant", [](MultirotorParams& p) { p.thrust_constant = -1e-6; }},
      {"MultirotorParams.moment_constant", [](MultirotorParams& p) { p.moment_constant = 0.0; }},
      {"MultirotorParams.max_rotor_speed", [&](MultirotorParams& p) { p.max_rotor_speed = nan; }},
      {"MultirotorParams.max_rotor_speed", [](MultirotorParams& p) { p.max_rotor_speed = 300.0; }},  // cannot hover
      {"MultirotorParams.motor_time_constant_up", [](MultirotorParams& p) { p.motor_time_constant_up = 0.0; }},
      {"MultirotorParams.motor_time_constant_down", [](MultirotorParams& p) { p.motor_time_constant_down = -1.0; }},
  };
  EXPECT_NO_THROW(MultirotorParams{}.validate());
  for (const auto& [field, mutate] : cases) {
    MultirotorParams p;
    mutate(p);
    try {
      MultirotorPlant plant(p);
      ADD_FAILURE() << field << ": no throw";
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
      EXPECT_EQ(e.field(), field);
    }
  }
  EXPECT_THROW(MultirotorPlant({}, 0.0), InvalidArgument);
}

TEST(MultirotorPlant, BadStatesAndCommandsAreRejected) {
  MultirotorPlant plant;
  const auto expect_field = [](const std::function<void()>& f, const std::string& field) {
    try {
      f();
      ADD_FAILURE() << field << ": no throw";
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  MultirotorState s;
  s.position.x() = std::numeric_limits<double>::quiet_NaN();
  expect_field([&] { plant.reset(s); }, "MultirotorState.position");
  s = MultirotorState{};
  s.attitude.coeffs().setZero();
  expect_field([&] { plant.reset(s); }, "MultirotorState.attitude");
  s = MultirotorState{};
  s.rotor_speeds(3) = 2.0 * plant.params().max_rotor_speed;
  expect_field([&] { plant.reset(s); }, "MultirotorState.rotor_speeds[3]");

  RotorSpeeds cmd = RotorSpeeds::Constant(500.0);
  cmd(2) = std::numeric_limits<double>::quiet_NaN();
  expect_field([&] { plant.step(cmd, kDt); }, "rotor_speed_commands[2]");
  expect_field([&] { plant.step(RotorSpeeds::Zero(), 0.0); }, "MultirotorPlant.step.dt");
  // A rejected step leaves the state alone.
  EXPECT_EQ(plant.time(), 0.0);

  // A non-unit attitude is accepted and normalised.
  s = MultirotorState{};
  s.attitude.coeffs() << 0.0, 0.0, 0.0, 3.0;
  plant.reset(s);
  EXPECT_NEAR(plant.attitude().norm(), 1.0, 1e-15);
}

// ---- (j) no heap allocation in step ----
TEST(MultirotorPlant, StepDoesNotAllocate) {
  MultirotorPlant plant;
  RotorSpeeds cmd;
  cmd << 500.0, 520.0, 480.0, 510.0, 530.0, 470.0;
  Vector3 sink = Vector3::Zero();
  AllocationCounter guard;
  for (int k = 0; k < 100; ++k) {
    plant.step(cmd, 0.01);
    sink += plant.euler_zyx() + plant.body_torque();
  }
  guard.stop();
  EXPECT_EQ(guard.eigen(), 0);
  EXPECT_EQ(guard.news(), 0);
  EXPECT_EQ(guard.mallocs(), 0);
  EXPECT_TRUE(sink.allFinite());
}

TEST(MultirotorPlant, AllocationGuardCatchesAllocations) {
  AllocationCounter guard;
  Eigen::VectorXd dynamic(16);
  dynamic.setOnes();
  g_escape = new double(dynamic.sum());  // escapes, so the compiler cannot elide it
  guard.stop();
  EXPECT_GE(guard.eigen(), 1);
  EXPECT_GE(guard.news(), 1);
  delete g_escape;
}

}  // namespace
