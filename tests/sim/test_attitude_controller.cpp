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

#include "sightline/sim/attitude_controller.hpp"
#include "sightline/sim/multirotor_plant.hpp"

namespace {

using sightline_test::AllocationCounter;
using sightline_test::g_eigen_assert_failures;

using sightline::AttitudeController;
using sightline::AttitudeControllerOutput;
using sightline::AttitudeControllerParams;
using sightline::InvalidArgument;
using sightline::kGravity;
using sightline::kNumRotors;
using sightline::MultirotorParams;
using sightline::MultirotorPlant;
using sightline::MultirotorState;
using sightline::RotorSpeeds;
using sightline::Vector3;
using Command = AttitudeController::Command;

constexpr double kDt = 1e-3;  // the low-level loop runs at the plant's 1 kHz
constexpr double kNmpcGain = 1.1;   // k_roll = k_pitch of the NMPC's attitude model
constexpr double kNmpcTau = 0.15;   // tau_roll = tau_pitch [s]

// Controller and plant in closed loop; `observe` sees every step.
struct Loop {
  MultirotorPlant plant;
  AttitudeController controller;
  AttitudeControllerOutput last;

  explicit Loop(const Vector3& p0 = Vector3(0.0, 0.0, 2.0)) { plant.reset(plant.hover_state(p0)); }
  void run(const Command& u, double duration, const std::function<void(const Loop&)>& observe = {}) {
    const int n = static_cast<int>(std::lround(duration / kDt));
    for (int k = 0; k < n; ++k) {
      last = controller.compute(u, plant.attitude(), plant.body_rates());
      plant.step(last.rotor_speed_commands, kDt);
      if (observe) observe(*this);
    }
  }
};

struct StepResponse {
  double final_value;  // mean over the last 0.5 s
  double t63;          // first time at 63.2 % of final_value [s]
  double overshoot;    // (peak - final) / final
  double tau_fit;      // least-squares tau of K (1 - exp(-t / tau)), K = the NMPC's k * cmd [s]
  double fit_rms;      // RMS residual of that fit over the first 1.5 s, relative to K
};

StepResponse measure(const std::vector<double>& t, const std::vector<double>& y, double model_gain) {
  StepResponse r{};
  double tail = 0.0;
  int n_tail = 0;
  for (std::size_t i = 0; i < t.size(); ++i)
    if (t[i] > t.back() - 0.5) tail += y[i], ++n_tail;
  r.final_value = tail / n_tail;
  r.t63 = -1.0;
  double peak = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (r.t63 < 0.0 && y[i] / r.final_value >= 1.0 - std::exp(-1.0)) r.t63 = t[i];
    peak = std::max(peak, y[i] / r.final_value);
  }
  r.overshoot = peak - 1.0;
  double best = std::numeric_limits<double>::infinity();
  for (double tau = 0.01; tau < 0.6; tau += 1e-4) {
    double sse = 0.0;
    int n = 0;
    for (std::size_t i = 0; i < t.size() && t[i] <= 1.5; ++i, ++n) {
      const double e = y[i] - model_gain * (1.0 - std::exp(-t[i] / tau));
      sse += e * e;
    }
    const double rms = std::sqrt(sse / n);
    if (rms < best) best = rms, r.tau_fit = tau;
  }
  r.fit_rms = best / std::abs(model_gain);
  return r;
}

// ---- allocation ----
TEST(AttitudeController, PseudoInverseIsARightInverseOfTheAllocation) {
  AttitudeController c;
  const Eigen::Matrix4d product = c.allocation() * c.allocation_pinv();
  EXPECT_LT((product - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(AttitudeController, LevelHoverCommandGivesEqualTrimSpeeds) {
  AttitudeController c;
  const AttitudeControllerOutput out =
      c.compute(Command(kGravity, 0.0, 0.0, 0.0), Eigen::Quaterniond::Identity(), Vector3::Zero());
  const double w_hover = c.vehicle().hover_rotor_speed();
  EXPECT_LT((out.rotor_speed_commands.array() - w_hover).abs().maxCoeff(), 1e-9 * w_hover);
  EXPECT_LT(out.torque.norm(), 1e-12);
  EXPECT_NEAR(out.thrust, c.vehicle().mass * kGravity, 1e-12);
  EXPECT_FALSE(out.saturated || out.command_rejected || out.measurement_rejected);
}

TEST(AttitudeController, PlantProducesTheCommandedWrench) {
  AttitudeController c;
  MultirotorPlant plant;
  const Eigen::Quaterniond q = sightline::quaternion_from_euler_zyx(0.05, -0.08, 0.4);
  const Vector3 rates(0.3, -0.2, 0.1);
  const AttitudeControllerOutput out = c.compute(Command(10.5, 0.06, -0.06, 0.2), q, rates);
  ASSERT_FALSE(out.saturated);
  ASSERT_GT(out.torque.norm(), 0.05);
  MultirotorState s;
  s.attitude = q;
  s.body_rates = rates;
  s.rotor_speeds = out.rotor_speed_commands;
  plant.reset(s);  // rotors already at the commanded speeds: no lag
  EXPECT_NEAR(plant.thrust(), out.thrust, 1e-9 * out.thrust);
  EXPECT_LT((plant.body_torque() - out.torque).norm(), 1e-9);
}

// ---- (e) hover ----
TEST(AttitudeController, HoverThrustHoldsAltitude) {
  Loop loop;
  const Command hover(kGravity, 0.0, 0.0, 0.0);
  double max_dz = 0.0;
  loop.run(hover, 10.0, [&](const Loop& l) { max_dz = std::max(max_dz, std::abs(l.plant.position().z() - 2.0)); });
  EXPECT_LT(max_dz, 0.03);
  EXPECT_LT(loop.plant.velocity().norm(), 1e-3);
  EXPECT_LT(loop.plant.euler_zyx().head<2>().norm(), 1e-6);
}

TEST(AttitudeController, RecoversLevelFromADisturbedAttitude) {
  Loop loop;
  MultirotorState s = loop.plant.hover_state(Vector3(0.0, 0.0, 2.0), 0.3);
  s.attitude = sightline::quaternion_from_euler_zyx(0.1, -0.05, 0.3);
  s.body_rates = Vector3(0.3, -0.2, 0.1);
  loop.plant.reset(s);
  loop.run(Command(kGravity, 0.0, 0.0, 0.0), 3.0);
  EXPECT_LT(loop.plant.euler_zyx().head<2>().norm(), 1e-4);
  EXPECT_LT(loop.plant.body_rates().norm(), 1e-4);
  // Nothing closes the altitude loop: the transient leaves a small vertical velocity
  // (rotors speed up faster than they slow down, so thrust overshoots), which then stays.
  const double vz = loop.plant.velocity().z();
  EXPECT_LT(std::abs(vz), 0.05);
  loop.run(Command(kGravity, 0.0, 0.0, 0.0), 7.0);
  EXPECT_NEAR(loop.plant.velocity().z(), vz, 1e-3);
  EXPECT_LT(loop.plant.body_rates().norm(), 1e-4);
}

// ---- (f) roll and pitch steps against the NMPC's first-order model ----
struct StepCase {
  int axis;    // 0 roll, 1 pitch
  double cmd;  // [rad]
};

class AttitudeStep : public ::testing::TestWithParam<StepCase> {};

TEST_P(AttitudeStep, TracksLikeTheNmpcFirstOrderModel) {
  const StepCase c = GetParam();
  Loop loop;
  Command u(kGravity, 0.0, 0.0, 0.0);
  u(1 + c.axis) = c.cmd;
  std::vector<double> t, y;
  loop.run(u, 3.0, [&](const Loop& l) {
    t.push_back(l.plant.time());
    y.push_back(l.plant.euler_zyx()(c.axis) / c.cmd);  // normalised: positive for both signs
  });
  const StepResponse r = measure(t, y, kNmpcGain);
  std::printf("%s step %+.2f rad: final %.4f x cmd (NMPC %.2f), t63 %.3f s, overshoot %.2f %%, "
              "fitted tau %.4f s (NMPC %.2f), fit rms %.2f %%\n",
              c.axis == 0 ? "roll" : "pitch", c.cmd, r.final_value, kNmpcGain, r.t63, 100.0 * r.overshoot,
              r.tau_fit, kNmpcTau, 100.0 * r.fit_rms);
  EXPECT_NEAR(r.final_value, kNmpcGain, 0.05 * kNmpcGain);
  EXPECT_GT(r.t63, 0.08);
  EXPECT_LT(r.t63, 0.3);
  EXPECT_LE(r.overshoot, 0.2);
  EXPECT_NEAR(r.tau_fit, kNmpcTau, 0.03);
  EXPECT_LT(r.fit_rms, 0.05);  // roughly first order
  // The other tilt axis stays put.
  EXPECT_LT(std::abs(loop.plant.euler_zyx()(1 - c.axis)), 1e-3);
}

INSTANTIATE_TEST_SUITE_P(RollAndPitch, AttitudeStep,
                         ::testing::Values(StepCase{0, 0.2}, StepCase{0, -0.2}, StepCase{1, 0.2},
                                           StepCase{1, -0.2}, StepCase{0, 0.45}, StepCase{1, 0.45}),
                         [](const ::testing::TestParamInfo<StepCase>& param_info) {
                           const StepCase& c = param_info.param;
                           return std::string(c.axis == 0 ? "Roll" : "Pitch") + (c.cmd > 0 ? "Pos" : "Neg") +
                                  std::to_string(static_cast<int>(std::lround(std::abs(c.cmd) * 100)));
                         });

TEST(AttitudeController, BankAngleHeldWhileYawing) {
  // A banked, yawing vehicle has a steady body pitch rate: damping it towards zero would
  // leave a pitch offset (~0.026 rad here), and without the gyroscopic feed-forward
  // omega x J omega the roll would fall short by ~1e-3 rad.
  Loop loop;
  loop.run(Command(kGravity, 0.2, 0.0, 0.8), 4.0);
  const Vector3 euler = loop.plant.euler_zyx();
  EXPECT_NEAR(euler(0), kNmpcGain * 0.2, 1e-4);
  EXPECT_LT(std::abs(euler(1)), 1e-4);
}

// ---- (g) yaw rate ----
TEST(AttitudeController, TracksYawRateCommands) {
  for (double cmd : {0.5, -0.8}) {
    Loop loop;
    double t63 = -1.0, max_tilt = 0.0;
    loop.run(Command(kGravity, 0.0, 0.0, cmd), 3.0, [&](const Loop& l) {
      if (t63 < 0.0 && l.plant.body_rates().z() / cmd >= 1.0 - std::exp(-1.0)) t63 = l.plant.time();
      max_tilt = std::max(max_tilt, l.plant.euler_zyx().head<2>().norm());
    });
    const double yaw0 = loop.plant.euler_zyx()(2);
    loop.run(Command(kGravity, 0.0, 0.0, cmd), 0.5);
    const double yaw_rate = std::remainder(loop.plant.euler_zyx()(2) - yaw0, 2.0 * std::numbers::pi) / 0.5;
    std::printf("yaw-rate step %+.2f rad/s: t63 %.3f s, mean Euler yaw rate after 3 s %.4f rad/s\n", cmd, t63,
                yaw_rate);
    EXPECT_NEAR(yaw_rate, cmd, 0.02 * std::abs(cmd));
    EXPECT_GT(t63, 0.0);
    EXPECT_LT(t63, 0.5);
    EXPECT_LT(max_tilt, 1e-3);
  }
}

// ---- (h) limits and non-finite inputs ----
TEST(AttitudeController, AbsurdThrustNeverExceedsTheRotorLimit) {
  Loop loop;
  const double w_max = loop.plant.params().max_rotor_speed;
  double highest_cmd = 0.0, highest_state = 0.0;
  bool always_saturated = true;
  loop.run(Command(1000.0, 0.1, -0.1, 0.5), 1.0, [&](const Loop& l) {
    highest_cmd = std::max(highest_cmd, l.last.rotor_speed_commands.maxCoeff());
    highest_state = std::max(highest_state, l.plant.rotor_speeds().maxCoeff());
    always_saturated = always_saturated && l.last.saturated;
  });
  EXPECT_LE(highest_cmd, w_max);
  EXPECT_LE(highest_state, w_max);
  EXPECT_TRUE(always_saturated);
  EXPECT_TRUE(loop.last.rotor_speed_commands.allFinite());
}

TEST(AttitudeController, NonFiniteCommandsAreReplacedByLevelHover) {
  AttitudeController c;
  const Eigen::Quaterniond q = sightline::quaternion_from_euler_zyx(0.1, 0.05, 0.2);
  const Vector3 rates(0.2, -0.1, 0.3);
  const AttitudeControllerOutput fallback = c.compute(Command(kGravity, 0.0, 0.0, 0.0), q, rates);
  for (int i = 0; i < 4; ++i)
    for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
      Command u(12.0, 0.3, -0.2, 0.5);
      u(i) = bad;
      const AttitudeControllerOutput out = c.compute(u, q, rates);
      EXPECT_TRUE(out.command_rejected) << "entry " << i;
      EXPECT_TRUE(out.rotor_speed_commands.allFinite());
      EXPECT_EQ(out.rotor_speed_commands, fallback.rotor_speed_commands) << "entry " << i;
      EXPECT_EQ(out.thrust, c.vehicle().mass * kGravity);
    }
  EXPECT_FALSE(fallback.command_rejected);
}

TEST(AttitudeController, NonFiniteCommandsInClosedLoopLevelTheVehicle) {
  Loop loop;
  MultirotorState s = loop.plant.hover_state(Vector3(0.0, 0.0, 2.0));
  s.attitude = sightline::quaternion_from_euler_zyx(0.2, -0.1, 0.0);
  loop.plant.reset(s);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  bool always_flagged = true;
  loop.run(Command(nan, nan, nan, nan), 3.0, [&](const Loop& l) { always_flagged = always_flagged && l.last.command_rejected; });
  EXPECT_TRUE(always_flagged);
  EXPECT_LT(loop.plant.euler_zyx().head<2>().norm(), 1e-4);
  EXPECT_TRUE(loop.plant.position().allFinite());
}

TEST(AttitudeController, NonFiniteMeasurementsSendTrimSpeeds) {
  AttitudeController c;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Eigen::Quaterniond bad_q = Eigen::Quaterniond::Identity();
  bad_q.x() = nan;
  const AttitudeControllerOutput a = c.compute(Command(12.0, 0.1, 0.1, 0.0), bad_q, Vector3::Zero());
  const AttitudeControllerOutput b = c.compute(Command(12.0, 0.1, 0.1, 0.0), Eigen::Quaterniond::Identity(),
                                               Vector3(0.0, nan, 0.0));
  for (const AttitudeControllerOutput& out : {a, b}) {
    EXPECT_TRUE(out.measurement_rejected);
    EXPECT_TRUE(out.rotor_speed_commands.allFinite());
    EXPECT_LT((out.rotor_speed_commands.array() - c.vehicle().hover_rotor_speed()).abs().maxCoeff(), 1e-9);
  }
}

// ---- (i) validation ----
TEST(AttitudeController, BadParametersNameTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<std::pair<std::string, std::function<void(AttitudeControllerParams&)>>> cases = {
      {"AttitudeControllerParams.command_gain", [](AttitudeControllerParams& p) { p.command_gain = 0.0; }},
      {"AttitudeControllerParams.roll_pitch_kp", [&](AttitudeControllerParams& p) { p.roll_pitch_kp = nan; }},
      {"AttitudeControllerParams.roll_pitch_kd", [](AttitudeControllerParams& p) { p.roll_pitch_kd = -1.0; }},
      {"AttitudeControllerParams.yaw_rate_kp", [](AttitudeControllerParams& p) {
         p.yaw_rate_kp = std::numeric_limits<double>::infinity();
       }},
  };
  EXPECT_NO_THROW(AttitudeControllerParams{}.validate());
  for (const auto& [field, mutate] : cases) {
    AttitudeControllerParams p;
    mutate(p);
    try {
      AttitudeController c({}, p);
      ADD_FAILURE() << field << ": no throw";
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  }
  MultirotorParams vehicle;
  vehicle.inertia.x() = 0.0;
  try {
    AttitudeController c(vehicle);
    ADD_FAILURE() << "bad vehicle: no throw";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("MultirotorParams.inertia[0]"), std::string::npos) << e.what();
  }
}

// ---- (j) no heap allocation ----
TEST(AttitudeController, ComputeAndClosedLoopStepDoNotAllocate) {
  AttitudeController c;
  MultirotorPlant plant;
  const Command u(10.5, 0.2, -0.1, 0.3);
  double sink = 0.0;
  AllocationCounter guard;
  for (int k = 0; k < 200; ++k) {
    const AttitudeControllerOutput out = c.compute(u, plant.attitude(), plant.body_rates());
    plant.step(out.rotor_speed_commands, kDt);
    sink += out.torque.sum();
  }
  guard.stop();
  EXPECT_EQ(guard.eigen(), 0);
  EXPECT_EQ(guard.news(), 0);
  EXPECT_EQ(guard.mallocs(), 0);
  EXPECT_TRUE(std::isfinite(sink));
}

}  // namespace
