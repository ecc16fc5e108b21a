// The closed loop with controllers other than the default: a user's PD controller (no
// optimisation at all) flies the scenario and its metrics come out of the same loop; the
// paper's NMPC built by hand, and through a campaign's factory, flies exactly as the default;
// a problem with an extra term flies as an NmpcController; observers see every event.
#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <vector>
#include <numbers>

#include <gtest/gtest.h>

#include "sightline/costs/autodiff_cost.hpp"
#include "sightline/sim/campaign.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/nmpc_controller.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"
#include "support/pd_controller.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

using sightline_test::PdController;

Scenario open_field(bool box_in_the_way) {
  Scenario s = default_scenario();
  s.obstacles.clear();
  if (box_in_the_way) s.obstacles.push_back(BoxObstacle{"post", Vector3(3.0, 0.0, 1.5), Vector3(0.3, 0.3, 3.0)});
  s.goals.list = {Vector2(5.0, 0.0)};
  s.goals.start_at_random_goal = false;
  s.goals.period = 8.0;
  s.dynamic_obstacle.enabled = false;
  return s;
}

struct Counter final : FlightObserver {
  int goals = 0, spawns = 0, steps = 0;
  void on_goal(const GoalRecord&) override { ++goals; }
  void on_spawn(const SpawnRecord&) override { ++spawns; }
  void on_step(const StepRecord&) override { ++steps; }
};

TEST(Controller, AUsersControllerFliesTheClosedLoopAndIsMeasuredByIt) {
  auto pd = std::make_unique<PdController>();
  PdController& c = *pd;
  Flight flight(open_field(false), 3, std::move(pd));
  Counter counter;
  flight.add_observer(counter);
  const FlightLog log = flight.run();
  const FlightMetrics& m = log.metrics;
  EXPECT_FALSE(m.failed()) << flight_summary(log);
  EXPECT_EQ(m.goals_reached, 1);
  EXPECT_EQ(m.steps, 800);
  EXPECT_EQ(c.resets, 1);
  EXPECT_EQ(c.steps, 800);
  EXPECT_NEAR(m.avg_thrust_g, 1.0, 0.05);
  EXPECT_LT(log.steps.back().goal_distance, 0.1);
  for (const StepRecord& r : log.steps) ASSERT_EQ(r.qp_iterations, 0);
  EXPECT_EQ(counter.steps, m.steps);
  EXPECT_EQ(counter.goals, m.goals_given);
  EXPECT_EQ(counter.spawns, 0);
}

TEST(Controller, TheLoopJudgesAUsersControllerLikeTheNmpc) {
  // The PD controller flies straight into the post; the NMPC goes round it.
  const Scenario s = open_field(true);
  const FlightLog pd = Flight(s, 3, std::make_unique<PdController>()).run();
  EXPECT_EQ(pd.metrics.failure, FailureReason::obstacle_collision) << flight_summary(pd);
  EXPECT_LE(pd.metrics.min_clearance, 0.0);  // the firefly body: 0 on contact (no depth)
  const FlightLog nmpc = fly(s, 3);
  EXPECT_FALSE(nmpc.metrics.failed()) << flight_summary(nmpc);
}

// Flying on through a failure (the soak's mode): the same first failure, at the same time,
// and every step flown; a PlantDisturbance puts the vehicle where it says, when it says.
TEST(Controller, TheLoopFliesOnThroughFailuresAndTakesDisturbances) {
  const Scenario s = open_field(true);
  const FlightLog stopped = Flight(s, 3, std::make_unique<PdController>()).run();
  ASSERT_EQ(stopped.failure, FailureReason::obstacle_collision);
  const FlightLog on = Flight(s, 3, std::make_unique<PdController>()).run({.stop_at_failure = false});
  EXPECT_EQ(on.failure, FailureReason::obstacle_collision);
  EXPECT_EQ(on.failure_time, stopped.failure_time);
  EXPECT_EQ(on.metrics.failure, FailureReason::obstacle_collision);
  EXPECT_EQ(on.steps.size(), 800u);
  for (std::size_t i = 0; i < stopped.steps.size(); ++i)
    ASSERT_EQ(on.steps[i].command, stopped.steps[i].command) << "step " << i;

  struct Teleport final : PlantDisturbance {
    int calls = 0;
    Vector3 to = Vector3::Zero();
    std::optional<MultirotorState> move(std::int64_t step, const Goal& goal, const MultirotorPlant& plant) override {
      ++calls;
      if (step != 100) return std::nullopt;
      to = goal.position + Vector3(0.0, 2.0, 0.0);
      return plant.hover_state(to, 0.5);
    }
  } teleport;
  Flight flight(open_field(false), 3, std::make_unique<PdController>());
  flight.set_disturbance(teleport);
  const FlightLog log = flight.run();
  EXPECT_EQ(teleport.calls, 800);
  EXPECT_EQ(log.steps[100].position, teleport.to);
  EXPECT_NEAR(log.steps[100].euler.z(), 0.5, 1e-12);
  EXPECT_GT((log.steps[99].position - teleport.to).norm(), 1.0);
  EXPECT_FALSE(log.metrics.failed()) << flight_summary(log);
}

TEST(Controller, ThePaperNmpcBuiltByHandFliesAsTheDefault) {
  Scenario s = default_scenario();
  s.goals.count = 2;
  s.goals.period = 4.0;
  const FlightLog a = fly(s, 7);
  const FlightLog b = Flight(s, 7, std::make_unique<NmpcController<PaperOcp>>(make_scenario_ocp(s), s)).run();
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t i = 0; i < a.steps.size(); ++i) {
    ASSERT_EQ(a.steps[i].command, b.steps[i].command) << "step " << i;
    ASSERT_EQ(a.steps[i].position, b.steps[i].position) << "step " << i;
  }
  EXPECT_EQ(a.spawns.size(), b.spawns.size());
  EXPECT_THROW(Flight(s, 7, std::unique_ptr<Controller>{}), InvalidArgument);
}

// The scenario's controller section is the solver's settings: the control period, the
// iterations per step (one RTI, or an SQP capped at them) and the solver tuning.
TEST(Controller, TheScenarioTunesTheNmpcsSolver) {
  Scenario s = parse_scenario(
      "controller:\n  iterations_per_step: 4\n  solver: {tolerance: 1e-8, hessian: gauss_newton, time_budget_us: 800, "
      "state_limit: 1e4, qp_factorization: dense}\n");
  NmpcController<PaperOcp> sqp(make_scenario_ocp(s), s);
  ASSERT_NE(sqp.sqp(), nullptr);
  EXPECT_EQ(sqp.rti(), nullptr);
  const RtiSettings& rs = sqp.solver().settings();
  EXPECT_EQ(rs.max_iterations, 4);
  EXPECT_EQ(rs.control_period, s.controller.control_period);
  EXPECT_EQ(rs.tolerance, 1e-8);
  EXPECT_EQ(rs.solve_hessian, HessianModel::gauss_newton);
  EXPECT_EQ(rs.time_budget_us, 800.0);
  EXPECT_EQ(rs.state_limit, 1e4);
  EXPECT_EQ(rs.qp_factorization, QpFactorization::dense);
  s.controller.iterations_per_step = 1;
  NmpcController<PaperOcp> rti(make_scenario_ocp(s), s);
  ASSERT_NE(rti.rti(), nullptr);
  EXPECT_EQ(rti.sqp(), nullptr);
  // The defaults are the solver's own.
  const RtiSettings solver_defaults{};
  const RtiSettings scene_defaults = scenario_rti_settings(default_scenario());
  EXPECT_EQ(scene_defaults.tolerance, solver_defaults.tolerance);
  EXPECT_EQ(scene_defaults.time_budget_us, solver_defaults.time_budget_us);
  EXPECT_EQ(scene_defaults.ipopt_fallback, solver_defaults.ipopt_fallback);
  EXPECT_EQ(scene_defaults.state_limit, solver_defaults.state_limit);
  EXPECT_EQ(scene_defaults.control_period, solver_defaults.control_period);
}

TEST(Controller, TheNmpcReportsARejectedObservationInsteadOfThrowing) {
  const Scenario s = open_field(true);
  NmpcController<PaperOcp> nmpc(make_scenario_ocp(s), s);
  std::vector<Obstacle> seen(1);
  seen[0].position = Vector3(3.0, 0.0, 1.5);
  seen[0].size = Vector3(0.3, 0.3, 3.0);
  Observation obs;
  obs.state = hover_state(Vector3(1.0, 0.0, 1.0));
  obs.goal = Goal{Vector3(5.0, 0.0, 1.0), 0.0};
  obs.new_goal = true;
  obs.target = s.target.position;
  obs.obstacles = seen;
  nmpc.reset(obs);
  EXPECT_EQ(nmpc.step(obs).status, SolverStatus::solved);
  obs.new_goal = false;
  std::vector<Obstacle> bad = seen;
  bad[0].position.x() = std::numeric_limits<double>::quiet_NaN();
  obs.obstacles = bad;
  const ControlResult& r = nmpc.step(obs);
  EXPECT_EQ(r.status, SolverStatus::invalid_input);
  EXPECT_TRUE(r.command.allFinite());
  EXPECT_EQ(nmpc.solver().ocp().environment().obstacles[0].position, seen[0].position);  // the last valid one
  obs.target.y() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(nmpc.step(obs).status, SolverStatus::invalid_input);
  obs.target = s.target.position;
  obs.obstacles = seen;
  EXPECT_EQ(nmpc.step(obs).status, SolverStatus::solved);
}

/// A preferred altitude, added to the paper's problem (examples/custom_cost.cpp has the same).
struct Altitude {
  static constexpr int nr = 1;
  template <class T>
  void operator()(const NodeContext&, const Eigen::Matrix<T, 9, 1>& x, const Eigen::Matrix<T, 4, 1>&,
                  Eigen::Matrix<T, 1, 1>& r) const {
    r[0] = T(4.0) * (x[M::kPz] - T(2.5));
  }
};
using AltitudeCost = AutoDiffCost<Altitude, M>;

TEST(Controller, CampaignsFlyAUsersProblemThroughAFactory) {
  Scenario s = open_field(false);
  s.seed = 5;
  CampaignOptions o;
  o.flights = 4;
  o.threads = 2;
  const std::vector<CampaignRow> rows{{"paper", s}};
  const auto plain = run_campaign(rows, o);
  o.controller = [](const Scenario& sc) {
    return std::make_unique<NmpcController<PaperOcpWith<AltitudeCost>>>(
        make_scenario_ocp(sc, AltitudeCost("altitude", Altitude{}, TermNodes::all)), sc);
  };
  const auto altitude = run_campaign(rows, o);
  ASSERT_EQ(plain.size(), altitude.size());
  for (std::size_t i = 0; i < plain.size(); ++i) {
    EXPECT_FALSE(altitude[i].metrics.failed());
    EXPECT_EQ(plain[i].seed, altitude[i].seed);
    // The extra term changes the flight: it is in the problem the NMPC solves.
    EXPECT_NE(plain[i].metrics.avg_thrust_g, altitude[i].metrics.avg_thrust_g);
  }
  o.controller = [](const Scenario& sc) { return make_paper_controller(sc); };
  const auto by_factory = run_campaign(rows, o);
  for (std::size_t i = 0; i < plain.size(); ++i)
    EXPECT_EQ(plain[i].metrics.avg_pixel_error, by_factory[i].metrics.avg_pixel_error);
}

}  // namespace
