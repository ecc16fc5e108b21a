// The emergency re-solves (sim/emergency_solver.hpp, controller.emergency): where the warm
// start is stuck on the wrong side of an obstacle that appeared on the plan, a start bent
// round it gives a feasible plan; the winner is the best of the starts by the stated rule and
// is the SQP's solve from that start; the RTI continues from it; no allocation; bad settings
// are named; a flight with them off is the default flight bit for bit.
#include "support/allocation_counter.hpp"  // first: before anything includes Eigen

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "sightline/sim/emergency_solver.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/nmpc_controller.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {
namespace {

using M = QuadrotorModel;
using Emergency = EmergencySolver<PaperOcp>;
using sightline_test::AllocationCounter;

// An open field and a straight flight along world x at the target's height band: the target
// at (10, 0, 1) lies on the line and the camera sits on the body's x-z plane, so the problem is
// exactly symmetric in y and the plan has y = 0 everywhere. A pole on that line is a saddle for
// any solver started on the line: no gradient pushes it left or right, and the pole is too tall
// to pass over or under.
struct StraightScene {
  Scenario s = default_scenario();
  Goal goal{};
  M::State x0 = M::State::Zero();
  StraightScene() {
    s.obstacles.clear();
    s.noise.obstacle = 0.0;
    s.camera.p_BC.y() = 0.0;
    s.goals.list = {Vector2(4.0, 0.0)};
    goal = goal_facing_target(Vector2(4.0, 0.0), s.target.position, s.camera.pitch);
    x0 = hover_state(Vector3(0.0, 0.0, goal.position.z()), goal.yaw);
  }
  Observation observation(std::span<const Obstacle> obstacles, bool new_goal = false) const {
    Observation o;
    o.state = x0;
    o.goal = goal;
    o.new_goal = new_goal;
    o.target = s.target.position;
    o.obstacles = obstacles;
    return o;
  }
  /// A 10 m pole at node `k` of the plan, on the line.
  Obstacle pole_on(const std::vector<M::State>& plan, int k) const {
    Obstacle o = static_detection(s, BoxObstacle{"pole", Vector3::Zero(), Vector3(0.15, 0.15, 10.0)},
                                  plan[static_cast<std::size_t>(k)].head<3>());
    o.position.y() = 0.0;
    return o;
  }
};

/// A controller that has flown `steps` steps from x0 towards the goal without obstacles.
std::unique_ptr<NmpcController<PaperOcp>> settled(const StraightScene& sc, const Scenario& s, int steps = 40) {
  auto c = std::make_unique<NmpcController<PaperOcp>>(make_scenario_ocp(s), s);
  c->reset(sc.observation({}, true));
  for (int i = 0; i < steps; ++i) (void)c->step(sc.observation({}, i == 0));
  return c;
}

double max_abs_y(const std::vector<M::State>& xs) {
  double m = 0.0;
  for (const auto& x : xs) m = std::max(m, std::abs(x[M::kPy]));
  return m;
}

TEST(EmergencySolver, BentStartsFindAFeasiblePlanWhereTheWarmStartIsStuck) {
  const StraightScene sc;
  auto c = settled(sc, sc.s);
  const auto& plan = c->rti()->states();
  ASSERT_EQ(max_abs_y(plan), 0.0);  // the symmetry the construction needs
  PaperOcp ocp = c->rti()->ocp();
  const Obstacle pole = sc.pole_on(plan, 5);
  ocp.set_obstacles(std::span<const Obstacle>(&pole, 1));
  EmergencySettings es;
  es.enabled = true;
  Emergency e(ocp, scenario_rti_settings(sc.s), es);
  const auto& r = e.solve(ocp, sc.x0, plan, c->rti()->inputs());
  ASSERT_EQ(r.starts, kMaxEmergencyGuesses);
  const auto& current = r.candidates[0];
  EXPECT_EQ(current.guess, EmergencyGuess::current);
  // The warm start stays on the line, through the pole on its slack.
  EXPECT_FALSE(current.feasible);
  EXPECT_GT(current.max_slack, 1e-2);
  // A bent start passes it with every row held.
  ASSERT_TRUE(r.best.solved);
  EXPECT_TRUE(r.best.feasible);
  EXPECT_TRUE(r.best.guess == EmergencyGuess::left || r.best.guess == EmergencyGuess::right)
      << to_string(r.best.guess);
  EXPECT_LE(r.best.max_slack, es.feasibility_tolerance);
  EXPECT_GT(max_abs_y(e.states()), 0.3);
  EXPECT_GE(r.feasible_starts, 1);
  EXPECT_TRUE(r.command.allFinite());
}

TEST(EmergencySolver, TheWinnerIsTheBestStartAndItsOwnSolve) {
  const StraightScene sc;
  auto c = settled(sc, sc.s);
  PaperOcp ocp = c->rti()->ocp();
  const Obstacle pole = sc.pole_on(c->rti()->states(), 5);
  ocp.set_obstacles(std::span<const Obstacle>(&pole, 1));
  EmergencySettings es;
  es.enabled = true;
  Emergency e(ocp, scenario_rti_settings(sc.s), es);
  const auto& r = e.solve(ocp, sc.x0, c->rti()->states(), c->rti()->inputs());
  ASSERT_TRUE(r.best.solved);
  // By the rule: no start ranks before the winner, and the winner is one of them.
  int same = 0;
  for (int i = 0; i < r.starts; ++i) {
    const auto& k = r.candidates[static_cast<std::size_t>(i)];
    EXPECT_EQ(k.guess, static_cast<EmergencyGuess>(i + 1));
    EXPECT_FALSE(Emergency::better(k, r.best)) << to_string(k.guess) << " beats " << to_string(r.best.guess);
    same += k.guess == r.best.guess && k.objective == r.best.objective;
  }
  EXPECT_EQ(same, 1);
  // The rule itself: solved before not, feasible before a lower objective, then the objective.
  Emergency::Candidate a, b;
  a.solved = b.solved = true;
  a.feasible = true;
  a.objective = 10.0;
  b.objective = 1.0;
  EXPECT_TRUE(Emergency::better(a, b));
  EXPECT_FALSE(Emergency::better(b, a));
  b.feasible = true;
  EXPECT_TRUE(Emergency::better(b, a));
  b.solved = false;
  EXPECT_TRUE(Emergency::better(a, b));
  EXPECT_FALSE(Emergency::better(a, a));  // a tie keeps the earlier start
  // The winner's trajectory is the SQP's solve from the winner's start, step for step.
  SqpSolver<PaperOcp> sqp(ocp, e.sqp().settings());
  std::vector<M::State> gx(c->rti()->states().size());
  std::vector<M::Input> gu(c->rti()->inputs().size());
  const auto th = Emergency::nearest_threat(ocp, c->rti()->states(), sc.x0);
  EXPECT_EQ(th.obstacle, 0);
  EXPECT_LT(th.ratio, 1.0);
  e.build_guess(r.best.guess, ocp, th, sc.x0, c->rti()->states(), c->rti()->inputs(), gx, gu);
  sqp.set_initial_guess(gx, gu);
  const auto& sum = sqp.solve(sc.x0);
  EXPECT_EQ(sum.objective, r.best.objective);
  EXPECT_EQ(sum.command, r.command);
  for (std::size_t k = 0; k < gx.size(); ++k) EXPECT_EQ(sqp.states()[k], e.states()[k]) << k;
}

TEST(EmergencySolver, TheStartsAreThePlanBentRoundTheThreatAndABrake) {
  const StraightScene sc;
  auto c = settled(sc, sc.s);
  PaperOcp ocp = c->rti()->ocp();
  const auto& xs = c->rti()->states();
  const Obstacle pole = sc.pole_on(xs, 5);
  ocp.set_obstacles(std::span<const Obstacle>(&pole, 1));
  EmergencySettings es;
  es.offset = 0.7;
  Emergency e(ocp, scenario_rti_settings(sc.s), es);
  const auto th = Emergency::nearest_threat(ocp, xs, sc.x0);
  std::vector<M::State> gx(xs.size());
  std::vector<M::Input> gu(c->rti()->inputs().size());
  const auto at = [&](EmergencyGuess g) {
    e.build_guess(g, ocp, th, sc.x0, xs, c->rti()->inputs(), gx, gu);
    return Vector3(gx[static_cast<std::size_t>(th.node)].head<3>() - xs[static_cast<std::size_t>(th.node)].head<3>());
  };
  // The plan moves along +x: left is +y, by the offset at the threat's node.
  EXPECT_TRUE(at(EmergencyGuess::left).isApprox(Vector3(0.0, 0.7, 0.0), 1e-12)) << at(EmergencyGuess::left);
  EXPECT_TRUE(at(EmergencyGuess::right).isApprox(Vector3(0.0, -0.7, 0.0), 1e-12));
  EXPECT_TRUE(at(EmergencyGuess::over).isApprox(Vector3(0.0, 0.0, 0.7), 1e-12));
  EXPECT_TRUE(at(EmergencyGuess::under).isApprox(Vector3(0.0, 0.0, -0.7), 1e-12));
  EXPECT_EQ(at(EmergencyGuess::current).norm(), 0.0);
  EXPECT_EQ(gx[0], sc.x0);
  // Braking: the velocity decays from the measured one with brake_time, hover inputs.
  M::State moving = sc.x0;
  moving[M::kVx] = 2.0;
  e.build_guess(EmergencyGuess::brake, ocp, th, moving, xs, c->rti()->inputs(), gx, gu);
  EXPECT_NEAR(gx.back()[M::kVx], 2.0 * std::exp(-ocp.horizon() * ocp.dt() / es.brake_time), 1e-12);
  EXPECT_LT(gx.back()[M::kPx] - moving[M::kPx], 2.0 * es.brake_time);
  for (const auto& u : gu) EXPECT_EQ(u, ocp.hover());
}

TEST(EmergencySolver, TheRtiContinuesFromTheWinner) {
  const StraightScene sc;
  Scenario s = sc.s;
  s.controller.emergency.enabled = true;
  s.controller.emergency.on_margin = false;  // re-solve only when the pole appears
  auto c = settled(sc, s);
  auto plain = settled(sc, sc.s);
  EXPECT_EQ(c->emergency()->result().starts, 0);  // no obstacle yet, no re-solve
  const Obstacle pole = sc.pole_on(c->rti()->states(), 5);
  const std::span<const Obstacle> with_pole(&pole, 1);
  const ControlResult r = c->step(sc.observation(with_pole));
  ASSERT_NE(r.emergency, EmergencyGuess::none);
  EXPECT_EQ(r.emergency, c->emergency()->result().best.guess);
  EXPECT_EQ(r.source, CommandSource::optimal);
  EXPECT_EQ(r.command, c->emergency()->result().command);
  const std::vector<M::State> winner = c->emergency()->states();
  for (std::size_t k = 0; k < winner.size(); ++k) EXPECT_EQ(c->rti()->states()[k], winner[k]) << k;
  // The next step is the RTI's again, from the winner shifted by the control period.
  const ControlResult next = c->step(sc.observation(with_pole));
  EXPECT_EQ(next.emergency, EmergencyGuess::none);
  EXPECT_EQ(next.status, SolverStatus::solved);
  EXPECT_EQ(next.source, CommandSource::optimal);
  const double f = s.controller.control_period / s.controller.dt;
  for (std::size_t k = 0; k < winner.size(); ++k) {
    const M::State shifted = (1.0 - f) * winner[k] + f * winner[std::min(k + 1, winner.size() - 1)];
    EXPECT_LT((c->rti()->states()[k] - shifted).cwiseAbs().maxCoeff(), 1e-12) << k;
  }
  EXPECT_LE(c->rti()->summary().max_slack, s.controller.emergency.feasibility_tolerance);
  // Without the re-solve the same step stays on the line and takes slack through the pole.
  (void)plain->step(sc.observation(with_pole));
  (void)plain->step(sc.observation(with_pole));
  EXPECT_EQ(max_abs_y(plain->rti()->states()), 0.0);
  EXPECT_GT(plain->rti()->summary().max_slack, 1e-2);
}

TEST(EmergencySolver, EmergencyStepsDoNotAllocate) {
  const StraightScene sc;
  Scenario s = sc.s;
  s.controller.emergency.enabled = true;
  auto c = settled(sc, s);
  const Obstacle pole = sc.pole_on(c->rti()->states(), 4);
  const std::span<const Obstacle> with_pole(&pole, 1);
  int emergencies = 0;
  long allocations = 0;
  {
    AllocationCounter counter;
    for (int i = 0; i < 5; ++i) emergencies += c->step(sc.observation(with_pole)).emergency != EmergencyGuess::none;
    counter.stop();
    allocations = counter.all();
  }
  EXPECT_GE(emergencies, 1);  // the guard saw the re-solve
  EXPECT_EQ(allocations, 0);
}

TEST(EmergencySolver, BadSettingsThrowNamingTheField) {
  const StraightScene sc;
  const auto field_of = [&](const EmergencySettings& es, int iterations = 1) -> std::string {
    RtiSettings rs = scenario_rti_settings(sc.s);
    rs.max_iterations = iterations;
    try {
      NmpcController<PaperOcp> c(make_scenario_ocp(sc.s), rs, es);
    } catch (const InvalidArgument& e) {
      return e.field();
    }
    return "accepted";
  };
  EmergencySettings es;
  es.enabled = true;
  EXPECT_EQ(field_of(es), "accepted");
  EXPECT_EQ(field_of(es, 3), "controller.emergency.enabled");
  for (const int g : {0, 7}) {
    EmergencySettings b = es;
    b.guesses = g;
    EXPECT_EQ(field_of(b), "controller.emergency.guesses");
  }
  EmergencySettings b = es;
  b.max_iterations = 0;
  EXPECT_EQ(field_of(b), "controller.emergency.max_iterations");
  b = es;
  b.offset = 0.0;
  EXPECT_EQ(field_of(b), "controller.emergency.offset");
  b = es;
  b.brake_time = -1.0;
  EXPECT_EQ(field_of(b), "controller.emergency.brake_time");
  b = es;
  b.feasibility_tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(field_of(b), "controller.emergency.feasibility_tolerance");
  b = es;
  b.time_budget_us = -1.0;
  EXPECT_EQ(field_of(b), "controller.emergency.time_budget_us");
  Scenario s = sc.s;
  s.controller.emergency.guesses = 9;  // validated whether on or off
  try {
    s.validate();
    ADD_FAILURE() << "accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_EQ(e.field(), "controller.emergency.guesses");
  }
}

// A flight with the moving cube: the re-solves happen (the first when the cube appears), the
// log and the metrics count them alike; switched off, every other emergency key changed, the
// flight is the default's bit for bit.
Scenario cube_flight() {
  Scenario s = default_scenario();
  s.dynamic_obstacle.enabled = true;
  s.dynamic_obstacle.delay = 0.4;
  s.goals.period = 6.0;
  return s;
}

TEST(EmergencySolver, FlightsCountTheReSolvesAndAreUnchangedWhenOff) {
  Scenario s = cube_flight();
  const FlightLog base = fly(s, 7);
  Scenario off = s;
  off.controller.emergency.guesses = 2;
  off.controller.emergency.max_iterations = 3;
  off.controller.emergency.offset = 1.5;
  // compute_us differs run to run: compare everything but it.
  const FlightLog again = fly(off, 7);
  ASSERT_EQ(again.steps.size(), base.steps.size());
  for (std::size_t i = 0; i < base.steps.size(); ++i) {
    ASSERT_EQ(again.steps[i].command, base.steps[i].command) << i;
    ASSERT_EQ(again.steps[i].position, base.steps[i].position) << i;
    ASSERT_EQ(again.steps[i].emergency, EmergencyGuess::none);
  }
  Scenario on = s;
  on.controller.emergency.enabled = true;
  const FlightLog e = fly(on, 7);
  ASSERT_FALSE(e.spawns.empty());
  int counted = 0;
  for (const StepRecord& r : e.steps) counted += r.emergency != EmergencyGuess::none;
  EXPECT_EQ(counted, e.metrics.emergency_solves);
  // The step at which the cube appears re-solves, and log.csv carries the winner.
  const auto at_spawn = std::find_if(e.steps.begin(), e.steps.end(),
                                     [&](const StepRecord& r) { return r.t >= e.spawns[0].t - 1e-9; });
  ASSERT_NE(at_spawn, e.steps.end());
  EXPECT_NE(at_spawn->emergency, EmergencyGuess::none);
  EXPECT_NE(flight_csv(e).find(fmt::format(",{}\n", to_string(at_spawn->emergency))), std::string::npos);
  const FlightLog e2 = fly(on, 7);  // deterministic: capped by iterations, not by the clock
  ASSERT_EQ(e2.steps.size(), e.steps.size());
  for (std::size_t i = 0; i < e.steps.size(); ++i) {
    ASSERT_EQ(e2.steps[i].command, e.steps[i].command) << i;
    ASSERT_EQ(e2.steps[i].emergency, e.steps[i].emergency) << i;
  }
}

}  // namespace
}  // namespace sightline
