// The flight loop and its metrics: a short closed-loop flight, the collision geometry,
// metrics on a hand-made log, reproducibility from the seed.
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/sim/flight.hpp"

namespace {

using namespace sightline;

Scenario short_flight() {
  Scenario s = default_scenario();
  s.goals.list = {Vector2(4.0, -2.0)};  // from the start between the poles, past the second pole
  s.goals.start_at_random_goal = false;
  s.goals.period = 6.0;
  return s;
}

TEST(Flight, ShortClosedLoopFlightReachesItsGoalWithoutTouchingAnything) {
  const Scenario s = short_flight();
  const FlightLog log = fly(s, 11);
  const FlightMetrics& m = log.metrics;
  EXPECT_FALSE(m.failed()) << flight_summary(log);
  EXPECT_EQ(m.goals_reached, 1);
  EXPECT_GT(m.min_clearance, 0.0);
  EXPECT_EQ(m.steps, 600);
  EXPECT_EQ(m.failed_qp_count, 0);
  const StepRecord& last = log.steps.back();
  EXPECT_LT(last.goal_distance, s.goals.reach_tolerance);
  EXPECT_LT(last.velocity.norm(), 0.3);  // hovering at the goal
  EXPECT_LT(last.pixel.norm(), 30.0);    // and looking at the target
  // Phases: planning for the first planning_window, steady after.
  EXPECT_EQ(log.steps.front().phase, FlightPhase::planning);
  EXPECT_EQ(log.steps[49].phase, FlightPhase::planning);
  EXPECT_EQ(log.steps[50].phase, FlightPhase::steady);
  EXPECT_EQ(m.timing[static_cast<int>(FlightPhase::planning)].steps, 50);
  EXPECT_EQ(m.timing[static_cast<int>(FlightPhase::emergency)].steps, 0);
  for (const StepRecord& r : log.steps) {
    EXPECT_GT(r.compute_us, 0.0);
    ASSERT_TRUE(r.command.allFinite());
    EXPECT_GT(r.torque_norm, 0.0);
  }
}

TEST(Flight, SameSeedSameFlight) {
  Scenario s = short_flight();
  s.goals.period = 2.0;
  s.dynamic_obstacle.enabled = true;
  s.noise.position = 0.01;
  const FlightLog a = fly(s, 5), b = fly(s, 5), c = fly(s, 6);
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t k = 0; k < a.steps.size(); ++k) {
    EXPECT_EQ(a.steps[k].position, b.steps[k].position);
    EXPECT_EQ(a.steps[k].command, b.steps[k].command);
  }
  ASSERT_EQ(a.spawns.size(), 1u);
  EXPECT_EQ(a.spawns[0].position, b.spawns[0].position);
  EXPECT_NE(a.spawns[0].position, c.spawns[0].position);
}

TEST(Flight, DynamicObstacleAppearsOnThePlannedPathAfterTheDelay) {
  Scenario s = short_flight();
  s.goals.period = 1.5;
  s.goals.reach_tolerance = 100.0;  // only the spawn matters here
  s.dynamic_obstacle.enabled = true;
  s.dynamic_obstacle.delay = 0.4;
  s.dynamic_obstacle.jitter = 0.0;
  s.dynamic_obstacle.direction = DirectionRule::sphere;
  s.dynamic_obstacle.speed = 0.6;
  const FlightLog log = fly(s, 3);
  ASSERT_EQ(log.spawns.size(), 1u);
  EXPECT_NEAR(log.spawns[0].t, 0.4, 1e-9);
  EXPECT_NEAR(log.spawns[0].velocity.norm(), 0.6, 1e-12);
  // Towards the goal from the start: the planned path leaves the start.
  EXPECT_GT((log.spawns[0].position - s.vehicle.start).norm(), 0.5);
  const auto spawn_step = static_cast<std::size_t>(std::lround(0.4 / 0.01));
  EXPECT_FALSE(std::isfinite(log.steps[spawn_step - 1].dynamic_distance));
  EXPECT_TRUE(std::isfinite(log.steps[spawn_step].dynamic_distance));
  EXPECT_EQ(log.steps[spawn_step - 1].phase, FlightPhase::planning);
  EXPECT_EQ(log.steps[spawn_step].phase, FlightPhase::emergency);
  EXPECT_EQ(log.steps[spawn_step + 49].phase, FlightPhase::emergency);
  if (log.steps.size() > spawn_step + 50) {
    EXPECT_EQ(log.steps[spawn_step + 50].phase, FlightPhase::steady);
  }
  // It moves at its velocity.
  const StepRecord& later = log.steps[spawn_step + 20];
  EXPECT_LT((later.dynamic_position - (log.spawns[0].position + 0.2 * log.spawns[0].velocity)).norm(), 1e-9);
}

TEST(Flight, SpawnAtAppearancePutsTheCubeOnThePathBeingFlownAndAimsFromThere) {
  Scenario s = short_flight();
  s.goals.period = 3.0;
  s.goals.reach_tolerance = 100.0;  // only the spawn matters here
  s.dynamic_obstacle.enabled = true;
  s.dynamic_obstacle.delay = 0.8;
  s.dynamic_obstacle.jitter = 0.0;
  s.dynamic_obstacle.jump_fraction = 0.0;
  s.dynamic_obstacle.lead_time = 1.0;
  s.dynamic_obstacle.min_appear_distance = 0.0;
  s.dynamic_obstacle.direction = DirectionRule::towards_vehicle;
  s.dynamic_obstacle.speed = 0.5;
  const FlightLog at_goal = fly(s, 3);
  s.dynamic_obstacle.placement = sightline::SpawnPlacement::at_appearance;
  const FlightLog at_appearance = fly(s, 3);
  ASSERT_EQ(at_goal.spawns.size(), 1u);
  ASSERT_EQ(at_appearance.spawns.size(), 1u);
  const auto k = static_cast<std::size_t>(std::lround(0.8 / 0.01));  // the step it appears
  const auto k1 = static_cast<std::size_t>(std::lround(1.8 / 0.01));  // lead_time later
  ASSERT_GT(at_appearance.steps.size(), k1);
  // Until the cube appears the two flights are the same flight.
  EXPECT_EQ(at_goal.steps[k].position, at_appearance.steps[k].position);
  // At the goal the plan was still the hover plan at the start: that cube sits near the start.
  // Read when it appears, the plan 1 s ahead is where the vehicle then flies (in the flight
  // whose cube is left behind at the start; the other one swerves round its cube).
  const Vector3 later = at_goal.steps[k1].position;
  EXPECT_LT((at_appearance.spawns[0].position - later).norm(), 0.3);
  EXPECT_GT((at_goal.spawns[0].position - later).norm(), 1.0);
  EXPECT_LT((at_goal.spawns[0].position - s.vehicle.start).norm(), 0.2);
  // towards_vehicle aims at the vehicle's position at placement: at the goal the start, when
  // it appears the vehicle's position then.
  const Vector3 aim_goal = (s.vehicle.start - at_goal.spawns[0].position).normalized();
  const Vector3 aim_now = (at_appearance.steps[k].position - at_appearance.spawns[0].position).normalized();
  EXPECT_LT((at_goal.spawns[0].velocity - 0.5 * aim_goal).norm(), 0.05);
  EXPECT_LT((at_appearance.spawns[0].velocity - 0.5 * aim_now).norm(), 1e-9);
}

TEST(Flight, ComputeDelayHoldsThePreviousCommandAndCompensationPredictsOverIt) {
  Scenario s = short_flight();
  s.goals.period = 1.5;
  s.goals.reach_tolerance = 100.0;  // the first 1.5 s of the manoeuvre
  const FlightLog ideal = fly(s, 2);
  s.controller.delay_compensation = true;  // with no delay: nothing to predict, the same flight
  const FlightLog zero = fly(s, 2);
  s.controller.compute_delay = 0.01;  // one control period
  const FlightLog compensated = fly(s, 2);
  s.controller.delay_compensation = false;
  const FlightLog delayed = fly(s, 2);
  ASSERT_EQ(ideal.steps.size(), 150u);
  ASSERT_EQ(zero.steps.size(), 150u);
  ASSERT_EQ(delayed.steps.size(), 150u);
  ASSERT_EQ(compensated.steps.size(), 150u);
  for (std::size_t k = 0; k < ideal.steps.size(); ++k) EXPECT_EQ(zero.steps[k].command, ideal.steps[k].command);
  // The first command comes from the same measurement; the delay shows from the next step on.
  EXPECT_EQ(delayed.steps[0].command, ideal.steps[0].command);
  EXPECT_NE(delayed.steps[1].position, ideal.steps[1].position);
  // With a delay of one control period, the best a controller can do is the undelayed flight
  // one step late; predicting over the delay gets much closer to it than ignoring the delay.
  double err_delayed = 0.0, err_compensated = 0.0;
  for (std::size_t k = 0; k + 1 < ideal.steps.size(); ++k) {
    err_delayed += (delayed.steps[k + 1].position - ideal.steps[k].position).norm();
    err_compensated += (compensated.steps[k + 1].position - ideal.steps[k].position).norm();
  }
  EXPECT_LT(err_compensated, 0.5 * err_delayed) << err_compensated << " vs " << err_delayed;

  s.controller.compute_delay = 0.0101;  // longer than the control period
  try {
    (void)fly(s, 2);
    ADD_FAILURE() << "a compute delay beyond the control period must be rejected";
  } catch (const InvalidArgument& e) {
    EXPECT_EQ(e.field(), "controller.compute_delay");
  }
}

TEST(CollisionGeometry, SphereAgainstBoxAndGround) {
  const Vector3 c(1.0, 0.45, 2.0), size(0.15, 0.15, 4.0);
  EXPECT_FALSE(sphere_touches_box(Vector3(1.0, 0.0, 0.1), 0.32, c, size));   // the paper's start: 5.5 cm clear
  EXPECT_TRUE(sphere_touches_box(Vector3(1.0, 0.06, 2.0), 0.32, c, size));   // 0.315 from the face
  EXPECT_TRUE(sphere_touches_box(Vector3(1.0, 0.45, 4.3), 0.32, c, size));   // above the top, 0.3 away
  EXPECT_FALSE(sphere_touches_box(Vector3(1.0, 0.45, 4.33), 0.32, c, size));
  // Diagonal to a vertical edge: distance is Euclidean to the edge, not per axis.
  const double e = 0.075 + 0.3 / std::sqrt(2.0);
  EXPECT_TRUE(sphere_touches_box(Vector3(1.0 + e, 0.45 + e, 2.0), 0.32, c, size));
  EXPECT_FALSE(sphere_touches_box(Vector3(1.0 + e + 0.02, 0.45 + e + 0.02, 2.0), 0.32, c, size));
  EXPECT_TRUE(sphere_touches_ground(0.3, 0.32));
  EXPECT_FALSE(sphere_touches_ground(0.33, 0.32));

  StepRecord r;
  r.position = Vector3(0.0, 0.0, 0.1);
  r.static_clearance = 0.7;
  r.ground_clearance = -0.22;
  EXPECT_EQ(collision_of(r, false), FailureReason::none);  // still taking off
  EXPECT_EQ(collision_of(r, true), FailureReason::ground_collision);
  r.position.z() = -0.01;
  EXPECT_EQ(collision_of(r, false), FailureReason::ground_collision);
  r.position.z() = 2.0;
  r.ground_clearance = 1.68;
  EXPECT_EQ(collision_of(r, true), FailureReason::none);
  r.static_clearance = 0.0;
  EXPECT_EQ(collision_of(r, true), FailureReason::obstacle_collision);
  r.static_clearance = 0.7;
  r.dynamic_clearance = -0.2;
  EXPECT_EQ(collision_of(r, true), FailureReason::dynamic_collision);
}

// A log written by hand: four steps, one goal.
FlightLog hand_log() {
  FlightLog log;
  log.body.shape = BodyShape::sphere;
  log.body.radius = 0.3;
  log.goals.push_back(GoalRecord{Goal{Vector3(1, 0, 1), 0.0}, 0.0});
  const double us[4] = {100.0, 300.0, 50.0, 70.0};
  const FlightPhase ph[4] = {FlightPhase::planning, FlightPhase::planning, FlightPhase::steady, FlightPhase::emergency};
  for (int k = 0; k < 4; ++k) {
    StepRecord r;
    r.t = 0.01 * k;
    r.phase = ph[k];
    r.position = Vector3(0.0, 0.0, 1.0 + 0.1 * k);
    r.pixel = Vector2(3.0 * k, 4.0 * k);  // |s| = 0, 5, 10, 15
    r.torque_norm = 0.01 * (k + 1);
    r.thrust_g = 1.0 + 0.1 * k;
    r.static_distance = 1.0 - 0.1 * k;
    r.static_clearance = r.static_distance - 0.3;  // 0.7 ... 0.4
    r.compute_us = us[k];
    if (k == 2) r.source = CommandSource::previous_plan;
    if (k == 2) r.status = SolverStatus::infeasible;
    log.steps.push_back(r);
  }
  return log;
}

TEST(Metrics, HandMadeLog) {
  FlightLog log = hand_log();
  log.goals[0].t_reached = 0.02;
  const FlightMetrics m = compute_metrics(log, 10.0);
  EXPECT_FALSE(m.failed());
  EXPECT_EQ(m.steps, 4);
  EXPECT_EQ(m.goals_reached, 1);
  EXPECT_DOUBLE_EQ(m.avg_pixel_error, 7.5);
  EXPECT_DOUBLE_EQ(m.max_pixel_error, 15.0);
  EXPECT_DOUBLE_EQ(m.avg_torque, 0.025);
  EXPECT_DOUBLE_EQ(m.avg_thrust_g, 1.15);
  EXPECT_NEAR(m.min_clearance, 0.4, 1e-12);
  EXPECT_EQ(m.fallback_count, 1);
  EXPECT_EQ(m.failed_qp_count, 1);
  const PhaseTiming& p = m.timing[static_cast<int>(FlightPhase::planning)];
  EXPECT_EQ(p.steps, 2);
  EXPECT_DOUBLE_EQ(p.median_us, 100.0);
  EXPECT_DOUBLE_EQ(p.p99_us, 300.0);
  EXPECT_DOUBLE_EQ(p.max_us, 300.0);
  EXPECT_DOUBLE_EQ(p.mean_us, 200.0);
  EXPECT_EQ(m.timing[static_cast<int>(FlightPhase::steady)].steps, 1);
  EXPECT_DOUBLE_EQ(m.timing[static_cast<int>(FlightPhase::emergency)].max_us, 70.0);
}

TEST(Metrics, FailuresFromTheLog) {
  FlightLog log = hand_log();
  // The goal's period ended inside the log without it being reached.
  FlightMetrics m = compute_metrics(log, 0.03);
  EXPECT_EQ(m.failure, FailureReason::goal_timeout);
  EXPECT_NEAR(m.failure_time, 0.03, 1e-12);
  // Still within its period: no verdict yet.
  EXPECT_FALSE(compute_metrics(log, 10.0).failed());
  // A step inside a box.
  log.steps[3].static_clearance = -0.05;
  m = compute_metrics(log, 10.0);
  EXPECT_EQ(m.failure, FailureReason::obstacle_collision);
  EXPECT_DOUBLE_EQ(m.failure_time, 0.03);
  EXPECT_NEAR(m.min_clearance, -0.05, 1e-12);
  // A non-finite command comes first.
  log.steps[1].command[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(compute_metrics(log, 10.0).failure, FailureReason::non_finite_command);
}

TEST(Metrics, Percentiles) {
  std::vector<double> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);
  EXPECT_DOUBLE_EQ(percentile(v, 0.5), 50.0);
  EXPECT_DOUBLE_EQ(percentile(v, 0.99), 99.0);
  EXPECT_DOUBLE_EQ(percentile(v, 1.0), 100.0);
  std::vector<double> one{7.0};
  EXPECT_DOUBLE_EQ(percentile(one, 0.99), 7.0);
}

TEST(Flight, CsvHasOneLinePerStep) {
  Scenario s = short_flight();
  s.goals.period = 0.5;
  s.goals.reach_tolerance = 100.0;
  const FlightLog log = fly(s, 1);
  const std::string csv = flight_csv(log);
  EXPECT_EQ(static_cast<std::size_t>(std::count(csv.begin(), csv.end(), '\n')), log.steps.size() + 1);
  EXPECT_EQ(csv.rfind("t,goal,phase,", 0), 0u);
}

// Bounded resources (issue 27): a flight that does not hold its steps is measured the same,
// and its streamed log is the held log's bytes.
TEST(Flight, StreamedLogIsTheHeldLogAndMetricsDoNotNeedTheSteps) {
  Scenario s = short_flight();
  s.goals.period = 1.0;
  s.goals.reach_tolerance = 100.0;
  s.dynamic_obstacle.enabled = true;
  const std::string path = ::testing::TempDir() + "streamed_log.csv";
  Flight held(s, 3);
  FlightCsvWriter writer(path);
  held.add_observer(writer);
  const FlightLog a = held.run();
  writer.close();
  std::ifstream f(path, std::ios::binary);
  const std::string streamed{std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
  EXPECT_EQ(streamed, flight_csv(a));
  EXPECT_EQ(a.steps.size(), 100u);

  Flight lean(s, 3);
  EXPECT_EQ(lean.planned_steps(), 100);
  const FlightLog b = lean.run({.keep_steps = false});
  EXPECT_TRUE(b.steps.empty());
  ASSERT_EQ(b.spawns.size(), 1u);
  EXPECT_EQ(b.goals.size(), a.goals.size());
  const FlightMetrics &ma = a.metrics, &mb = b.metrics;
  EXPECT_EQ(mb.steps, ma.steps);
  EXPECT_EQ(mb.failure, ma.failure);
  EXPECT_EQ(mb.avg_pixel_error, ma.avg_pixel_error);
  EXPECT_EQ(mb.max_pixel_error, ma.max_pixel_error);
  EXPECT_EQ(mb.avg_torque, ma.avg_torque);
  EXPECT_EQ(mb.min_clearance, ma.min_clearance);
  EXPECT_EQ(mb.fallback_count, ma.fallback_count);
  for (int p = 0; p < kNumFlightPhases; ++p) EXPECT_EQ(mb.timing[p].steps, ma.timing[p].steps);
  // The loop's metrics are compute_metrics() of its log, compute times included.
  const FlightMetrics mc = compute_metrics(a, s.goals.period);
  EXPECT_EQ(mc.avg_pixel_error, ma.avg_pixel_error);
  EXPECT_EQ(mc.timing[1].median_us, ma.timing[1].median_us);
  EXPECT_EQ(mc.goals_reached, ma.goals_reached);
}

TEST(Flight, StopsAfterMaxStepsAndMakesGoalsAsTheyAreGiven) {
  Scenario s = default_scenario();
  s.goals.count = 1'000'000;  // 10^6 steps of 10 ms: held, some 300 MB; flown here for 30 steps
  s.goals.period = 0.01;
  s.goals.reach_tolerance = 100.0;
  Flight f(s, 2);
  EXPECT_EQ(f.planned_steps(), 1'000'000);
  const FlightLog log = f.run({.keep_steps = true, .max_steps = 30});
  EXPECT_EQ(log.steps.size(), 30u);
  EXPECT_EQ(log.goals.size(), 30u);  // one per step, each sampled when given
  EXPECT_FALSE(log.metrics.failed()) << flight_summary(log);
  // The same goals as a flight that flies them all: goal k does not depend on when it is made.
  s.goals.count = 3;
  const FlightLog all = fly(s, 2);
  for (std::size_t k = 0; k < 3; ++k) EXPECT_EQ(all.goals[k].goal.position, log.goals[k].goal.position);
}

// Legal but suspicious tunings are warned of (issue 27): they flew to "ok" silently.
TEST(Flight, SuspiciousTuningsAreWarnedOf) {
  EXPECT_TRUE(preflight_warnings(default_scenario(), 1).empty());
  Scenario s = default_scenario();
  s.controller.perception_h = 1e12;
  const std::vector<std::string> w = preflight_warnings(s, 1);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("did not come from its own QP"), std::string::npos) << w[0];
  s = default_scenario();
  s.controller.dt = 10.0;  // a 100 s horizon
  EXPECT_EQ(preflight_warnings(s, 1).size(), 1u);

  FlightMetrics m;
  m.steps = 1000;
  m.fallback_count = 50;
  m.avg_pixel_error = 400.0;
  EXPECT_TRUE(tuning_warnings(default_scenario(), m).empty());  // 5 %, and inside the 446 px half-diagonal
  m.fallback_count = 51;
  m.avg_pixel_error = 2105.0;
  const std::vector<std::string> v = tuning_warnings(default_scenario(), m);
  ASSERT_EQ(v.size(), 2u);
  EXPECT_NE(v[0].find("51 of 1000 control steps (5.1 %)"), std::string::npos) << v[0];
  EXPECT_NE(v[1].find("2105 px exceeds the image's half-diagonal 446 px"), std::string::npos) << v[1];
}

}  // namespace
