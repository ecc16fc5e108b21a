// The closed attitude loop's identification (sim/attitude_identification.hpp), the scenario's
// attitude_model mapped into the NMPC, and the plan-tracking error (sim/plan_tracking.hpp).
#include "support/allocation_counter.hpp"  // first: before anything includes Eigen

#include <cmath>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/models/quadrotor_model.hpp"
#include "sightline/models/rk4.hpp"
#include "sightline/sim/attitude_identification.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/nmpc_controller.hpp"
#include "sightline/sim/plan_tracking.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/sim/scenario_problem.hpp"

namespace {

using sightline::AttitudeAxis;
using sightline::AttitudeControllerParams;
using sightline::FirstOrderFit;
using sightline::InvalidArgument;
using sightline::MultirotorParams;
using sightline::QuadrotorModel;
using sightline::QuadrotorParams;
using sightline::Scenario;
using sightline::SecondOrderFit;
using sightline::StepResponse;
using sightline::Vector3;

// The roll of the NMPC's own model (exactly first order), stepped from rest and sampled every
// dt: a loop whose first-order constants are known.
StepResponse model_roll_step(const QuadrotorParams& p, double amplitude, double duration, double dt) {
  const QuadrotorModel model(p);
  const sightline::Rk4<QuadrotorModel> rk4{};
  QuadrotorModel::State x = QuadrotorModel::State::Zero();
  const QuadrotorModel::Input u(sightline::kGravity, amplitude, 0.0, 0.0);
  StepResponse r;
  r.axis = AttitudeAxis::roll;
  r.amplitude = amplitude;
  r.dt = dt;
  r.response.push_back(x[QuadrotorModel::kRoll]);
  for (int k = 0; k < static_cast<int>(std::lround(duration / dt)); ++k) {
    QuadrotorModel::State next;
    rk4.integrate(model, x, u, dt, next);
    x = next;
    r.response.push_back(x[QuadrotorModel::kRoll]);
  }
  return r;
}

// y'' = wn^2 (k a - y) - 2 zeta wn y' by RK4 in 100 substeps a sample (not the closed form the
// fit uses), from rest.
StepResponse second_order_data(double wn, double zeta, double gain, double amplitude, double duration, double dt) {
  StepResponse r;
  r.axis = AttitudeAxis::pitch;
  r.amplitude = amplitude;
  r.dt = dt;
  double y = 0.0, v = 0.0;
  const auto f = [&](double yy, double vv, double& dy, double& dv) {
    dy = vv;
    dv = wn * wn * (gain * amplitude - yy) - 2.0 * zeta * wn * vv;
  };
  const double h = dt / 100.0;
  r.response.push_back(y);
  for (int k = 0; k < static_cast<int>(std::lround(duration / dt)); ++k) {
    for (int j = 0; j < 100; ++j) {
      double a1, b1, a2, b2, a3, b3, a4, b4;
      f(y, v, a1, b1);
      f(y + 0.5 * h * a1, v + 0.5 * h * b1, a2, b2);
      f(y + 0.5 * h * a2, v + 0.5 * h * b2, a3, b3);
      f(y + h * a3, v + h * b3, a4, b4);
      y += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      v += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
    }
    r.response.push_back(y);
  }
  return r;
}

std::vector<StepResponse> plant_steps(AttitudeAxis axis, const std::vector<double>& amplitudes, double duration,
                                      const AttitudeControllerParams& gains = {}) {
  std::vector<StepResponse> r;
  for (const double a : amplitudes)
    r.push_back(sightline::record_step_response(MultirotorParams{}, gains, axis, a, duration));
  return r;
}

TEST(AttitudeIdentification, FirstOrderFitGivesBackAKnownFirstOrderLoop) {
  QuadrotorParams p;
  p.tau_roll = 0.23;
  p.k_roll = 0.93;
  const std::vector<StepResponse> r = {model_roll_step(p, 0.1, 1.5, 5e-3), model_roll_step(p, -0.4, 1.5, 5e-3)};
  const FirstOrderFit f = sightline::fit_first_order(r);
  EXPECT_NEAR(f.tau, 0.23, 1e-5);
  EXPECT_NEAR(f.gain, 0.93, 1e-6);
  EXPECT_LT(f.rms, 1e-6);
  for (const StepResponse& s : r) EXPECT_LT(sightline::fit_residual(f, s), 1e-6);
}

TEST(AttitudeIdentification, SecondOrderFitGivesBackKnownLoops) {
  for (const double zeta : {0.45, 1.0, 1.8}) {
    const std::vector<StepResponse> r = {second_order_data(9.0, zeta, 1.07, 0.2, 2.0, 2e-3),
                                         second_order_data(9.0, zeta, 1.07, -0.35, 2.0, 2e-3)};
    const SecondOrderFit f = sightline::fit_second_order(r);
    EXPECT_NEAR(f.natural_frequency, 9.0, 1e-3) << "zeta " << zeta;
    EXPECT_NEAR(f.damping, zeta, 1e-4) << "zeta " << zeta;
    EXPECT_NEAR(f.gain, 1.07, 1e-5) << "zeta " << zeta;
    EXPECT_LT(f.rms, 1e-6) << "zeta " << zeta;
    // A first-order model cannot follow an oscillating step: the error measure can fail.
    if (zeta < 0.5) {
      EXPECT_GT(sightline::fit_first_order(r).rms, 0.05);
    }
  }
}

// The plant (rigid body, rotor lag) under its PD attitude controller at 1 kHz, steps up to the
// input bound 0.45 rad: the first-order fit reproduces each recorded step within 6 % of its
// final value (measured 4.3-5.3 %), the second-order one within 2 % (1.2-1.6 %, docs/plant.md).
TEST(AttitudeIdentification, PlantRollAndPitchFitsReproduceTheRecordedSteps) {
  for (const AttitudeAxis axis : {AttitudeAxis::roll, AttitudeAxis::pitch}) {
    const std::vector<StepResponse> r = plant_steps(axis, {0.225, -0.225, 0.45, -0.45}, 1.0);
    const FirstOrderFit f1 = sightline::fit_first_order(r);
    const SecondOrderFit f2 = sightline::fit_second_order(r);
    SCOPED_TRACE(std::string(sightline::to_string(axis)));
    EXPECT_GT(f1.tau, 0.14);
    EXPECT_LT(f1.tau, 0.19);
    EXPECT_NEAR(f1.gain, AttitudeControllerParams{}.command_gain, 0.03);
    EXPECT_GT(f2.natural_frequency, 10.0);
    EXPECT_LT(f2.natural_frequency, 20.0);
    EXPECT_GT(f2.damping, 0.8);
    EXPECT_LT(f2.damping, 1.3);
    EXPECT_NEAR(f2.gain, AttitudeControllerParams{}.command_gain, 0.03);
    for (const StepResponse& s : r) {
      const double e1 = sightline::fit_residual(f1, s) / f1.gain, e2 = sightline::fit_residual(f2, s) / f2.gain;
      EXPECT_LT(e1, 0.06) << "step " << s.amplitude;
      EXPECT_LT(e2, 0.02) << "step " << s.amplitude;
      EXPECT_LT(e2, e1) << "step " << s.amplitude;
    }
  }
}

TEST(AttitudeIdentification, YawRateFollowsItsProportionalGain) {
  const AttitudeControllerParams gains{};
  const std::vector<StepResponse> r = plant_steps(AttitudeAxis::yaw_rate, {0.5, -0.5}, 2.0);
  const FirstOrderFit f = sightline::fit_first_order(r);
  EXPECT_NEAR(f.tau, 1.0 / gains.yaw_rate_kp, 0.05 / gains.yaw_rate_kp);
  EXPECT_NEAR(f.gain, 1.0, 0.01);
  for (const StepResponse& s : r) EXPECT_LT(sightline::fit_residual(f, s), 0.02);
}

TEST(AttitudeIdentification, StifferGainsIdentifyAFasterLoop) {
  AttitudeControllerParams stiff;
  stiff.roll_pitch_kp = 800.0;  // closed-loop poles at -20 and -40 rad/s instead of -10 and -20
  stiff.roll_pitch_kd = 60.0;
  const double tau_default = sightline::fit_first_order(plant_steps(AttitudeAxis::roll, {0.2}, 1.0)).tau;
  const double tau_stiff = sightline::fit_first_order(plant_steps(AttitudeAxis::roll, {0.2}, 1.0, stiff)).tau;
  EXPECT_LT(tau_stiff, 0.7 * tau_default);
}

TEST(AttitudeIdentification, BadInputIsNamed) {
  const auto field_of = [](auto&& f) {
    try {
      f();
    } catch (const InvalidArgument& e) {
      return e.field();
    }
    return std::string("(nothing thrown)");
  };
  const StepResponse good = model_roll_step(QuadrotorParams{}, 0.2, 0.5, 1e-2);
  EXPECT_EQ(field_of([] { (void)sightline::fit_first_order(std::span<const StepResponse>()); }), "fit.responses");
  StepResponse zero = good;
  zero.amplitude = 0.0;
  EXPECT_EQ(field_of([&] { (void)sightline::fit_first_order(std::span(&zero, 1)); }), "fit.responses[0].amplitude");
  StepResponse other = good;
  other.axis = AttitudeAxis::pitch;
  const std::vector<StepResponse> mixed = {good, other};
  EXPECT_EQ(field_of([&] { (void)sightline::fit_second_order(mixed); }), "fit.responses[1].axis");
  StepResponse nan = good;
  nan.response[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(field_of([&] { (void)sightline::fit_first_order(std::span(&nan, 1)); }), "fit.responses[0].response[3]");
  EXPECT_EQ(field_of([] {
              (void)sightline::record_step_response(MultirotorParams{}, {}, AttitudeAxis::roll, 0.2, -1.0);
            }),
            "record_step_response.duration");
}

// examples/scenarios/identified_attitude.yaml is sightline_identify_attitude's fit of the default
// vehicle (steps of 1/4 to 4/4 of the 0.45 rad bound, both signs, 1 s), to its 4 decimals.
TEST(AttitudeIdentification, ShippedIdentifiedFileIsTheFitOfTheDefaultVehicle) {
  const Scenario s = sightline::load_scenario(SIGHTLINE_SCENARIO_DIR "/identified_attitude.yaml");
  const std::vector<double> a = {0.1125, -0.1125, 0.225, -0.225, 0.3375, -0.3375, 0.45, -0.45};
  const FirstOrderFit roll = sightline::fit_first_order(plant_steps(AttitudeAxis::roll, a, 1.0));
  const FirstOrderFit pitch = sightline::fit_first_order(plant_steps(AttitudeAxis::pitch, a, 1.0));
  const sightline::AttitudeModelTuning& m = s.controller.attitude_model;
  EXPECT_NEAR(m.tau_roll, roll.tau, 5e-5);
  EXPECT_NEAR(m.tau_pitch, pitch.tau, 5e-5);
  EXPECT_NEAR(m.k_roll, roll.gain, 5e-5);
  EXPECT_NEAR(m.k_pitch, pitch.gain, 5e-5);
}

// ---- controller.attitude_model ----

Scenario identified_scenario() {
  Scenario s = sightline::default_scenario();
  s.controller.attitude_model = {0.16, 0.164, 1.12, 1.125};
  return s;
}

TEST(AttitudeModel, DefaultIsTheReferenceModel) {
  const sightline::AttitudeModelTuning a{};
  const QuadrotorParams p{};
  EXPECT_EQ(a.tau_roll, p.tau_roll);
  EXPECT_EQ(a.tau_pitch, p.tau_pitch);
  EXPECT_EQ(a.k_roll, p.k_roll);
  EXPECT_EQ(a.k_pitch, p.k_pitch);
}

TEST(AttitudeModel, ScenarioMapsIntoTheNmpcModel) {
  const Scenario s = identified_scenario();
  const sightline::PaperOcp ocp = sightline::make_scenario_ocp(s);
  const QuadrotorParams& p = ocp.model().params();
  EXPECT_EQ(p.tau_roll, 0.16);
  EXPECT_EQ(p.tau_pitch, 0.164);
  EXPECT_EQ(p.k_roll, 1.12);
  EXPECT_EQ(p.k_pitch, 1.125);
  EXPECT_EQ(p.gravity, QuadrotorParams{}.gravity);
}

TEST(AttitudeModel, YamlRoundTripAndBadValuesNamed) {
  const Scenario s = identified_scenario();
  const Scenario t = sightline::parse_scenario(sightline::to_yaml(s));
  EXPECT_EQ(sightline::to_yaml(t), sightline::to_yaml(s));
  EXPECT_EQ(t.controller.attitude_model.tau_pitch, 0.164);
  EXPECT_EQ(t.controller.attitude_model.k_roll, 1.12);
  const Scenario partial = sightline::parse_scenario("controller: {attitude_model: {tau_roll: 0.2}}\n");
  EXPECT_EQ(partial.controller.attitude_model.tau_roll, 0.2);
  EXPECT_EQ(partial.controller.attitude_model.tau_pitch, QuadrotorParams{}.tau_pitch);
  const auto key_of = [](const std::string& yaml) {
    try {
      (void)sightline::parse_scenario(yaml, "bad.yaml");
    } catch (const sightline::ScenarioError& e) {
      return e.key();
    }
    return std::string("(nothing thrown)");
  };
  EXPECT_EQ(key_of("controller: {attitude_model: {tau_roll: -0.15}}\n"), "controller.attitude_model.tau_roll");
  EXPECT_EQ(key_of("controller: {attitude_model: {k_pitch: 0}}\n"), "controller.attitude_model.k_pitch");
  EXPECT_EQ(key_of("controller: {attitude_model: {tau: 0.1}}\n"), "controller.attitude_model.tau");
  EXPECT_EQ(key_of("controller: {attitude_model: {k_roll: fast}}\n"), "controller.attitude_model.k_roll");
}

// ---- The plan-tracking error ----

// A controller whose plan is always the point `plan`.
class FixedPlan final : public sightline::Controller {
 public:
  explicit FixedPlan(Vector3 plan) : plan_(plan) {}
  void reset(const sightline::Observation&) override {}
  const sightline::ControlResult& step(const sightline::Observation&) override { return result_; }
  [[nodiscard]] std::optional<Vector3> planned_position(double lead_time) const override {
    return plan_ + Vector3(lead_time, 0.0, 0.0);
  }
  Vector3 plan_;

 private:
  sightline::ControlResult result_{};
};

TEST(PlanTracker, ComparesThePlanMadeOneLookaheadAgo) {
  FixedPlan c(Vector3(0.0, 0.0, 1.0));
  sightline::PlanTracker tracker(c, 0.03, 0.01);  // three steps
  sightline::StepRecord r;
  for (int k = 0; k < 10; ++k) {
    c.plan_ = Vector3(0.0, static_cast<double>(k), 1.0);  // the plan made at step k: (0.03, k, 1)
    r.position = Vector3(0.03, static_cast<double>(k - 3) + 0.5, 1.0);  // half a metre from step k - 3's
    tracker.on_step(r);
  }
  EXPECT_EQ(tracker.stats().samples, 7);  // steps 3..9
  EXPECT_NEAR(tracker.stats().rms(), 0.5, 1e-12);
  EXPECT_NEAR(tracker.stats().mean(), 0.5, 1e-12);
  EXPECT_NEAR(tracker.stats().max, 0.5, 1e-12);
  // A new goal: the plans made for the old one are not compared with the flight to the new one.
  r.goal = 1;
  r.position = Vector3(100.0, 0.0, 0.0);
  for (int k = 0; k < 3; ++k) tracker.on_step(r);
  EXPECT_EQ(tracker.stats().samples, 7);
  tracker.on_step(r);  // step 0 of goal 1's plan, three steps on
  EXPECT_EQ(tracker.stats().samples, 8);
}

TEST(PlanTracker, BadLookaheadIsNamed) {
  const FixedPlan c(Vector3::Zero());
  EXPECT_THROW(sightline::PlanTracker(c, 0.025, 0.01), InvalidArgument);
  EXPECT_THROW(sightline::PlanTracker(c, 0.0, 0.01), InvalidArgument);
  try {
    sightline::PlanTracker t(c, 0.025, 0.01);
  } catch (const InvalidArgument& e) {
    EXPECT_EQ(e.field(), "PlanTracker.lookahead");
  }
}

// A flight's steps less the first lookahead are compared, and the errors are those of a plan
// the vehicle flies: centimetres, not metres.
TEST(PlanTracker, FollowsAFlightOfThePaperNmpc) {
  for (const Scenario& s : {sightline::default_scenario(), identified_scenario()}) {
    sightline::Flight flight(s, 7);
    sightline::PlanTracker tracker(flight.controller(), 0.2, s.controller.control_period);
    flight.add_observer(tracker);
    const sightline::FlightLog log = flight.run({.max_steps = 300});
    ASSERT_FALSE(log.metrics.failed());
    EXPECT_EQ(tracker.stats().samples, 300 - 20);
    EXPECT_GT(tracker.stats().rms(), 0.0);
    EXPECT_LT(tracker.stats().rms(), 0.5);
  }
}

TEST(PlanTracker, ControlStepWithTheIdentifiedModelAndTheTrackerDoNotAllocate) {
  const Scenario s = identified_scenario();
  sightline::NmpcController<sightline::PaperOcp> c(sightline::make_scenario_ocp(s), s);
  sightline::Observation obs;
  obs.state = sightline::hover_state(Vector3(-2.0, 0.0, 3.0));
  obs.goal.position = Vector3(3.0, 1.0, 3.0);
  obs.target = s.target.position;
  c.reset(obs);
  sightline::PlanTracker tracker(c, 0.2, s.controller.control_period);
  sightline::StepRecord r;
  for (int k = 0; k < 5; ++k) (void)c.step(obs);  // first steps: initialisation
  sightline_test::AllocationCounter guard;
  for (int k = 0; k < 50; ++k) {
    (void)c.step(obs);
    r.position = obs.state.segment<3>(QuadrotorModel::kPx);
    tracker.on_step(r);
  }
  guard.stop();
  EXPECT_EQ(guard.all(), 0);
  EXPECT_EQ(tracker.stats().samples, 30);
}

}  // namespace
