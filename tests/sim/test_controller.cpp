// The closed loop with controllers other than the default: a user's PD controller (no
// optimisation at all) flies the scenario and its metrics come out of the same loop; the
// paper's NMPC built by hand, and through a campaign's factory, flies exactly as the default;
// a problem with an extra term flies as an NmpcController; observers see every event.
#include <cmath>
#include <limits>
#include <memory>
#include <vector>
#include <numbers>

#include <gtest/gtest.h>

#include "sightline/costs/autodiff_cost.hpp"
#include "sightline/sim/campaign.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/nmpc_controller.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

/// Position PD with gravity compensation, turned into thrust and roll and pitch commands; a
/// proportional yaw rate. Knows nothing of obstacles.
class PdController final : public Controller {
 public:
  int resets = 0, steps = 0;

  void reset(const Observation&) override { ++resets; }
  const ControlResult& step(const Observation& o) override {
    ++steps;
    const M::State& x = o.state;
    Vector3 a = 1.2 * (o.goal.position - x.segment<3>(M::kPx)) - 1.8 * x.segment<3>(M::kVx);
    if (const double h = a.head<2>().norm(); h > 3.0) a.head<2>() *= 3.0 / h;
    a.z() = std::clamp(a.z(), -4.0, 4.0) + kGravity;
    const double yaw = x[M::kYaw], cy = std::cos(yaw), sy = std::sin(yaw);
    const double ax = cy * a.x() + sy * a.y(), ay = -sy * a.x() + cy * a.y();
    const double yaw_error = std::remainder(o.goal.yaw - yaw, 2.0 * std::numbers::pi);
    out_.command << std::clamp(a.norm(), 5.0, 20.0), std::clamp(std::atan2(-ay, std::hypot(ax, a.z())), -0.45, 0.45),
        std::clamp(std::atan2(ax, a.z()), -0.45, 0.45), std::clamp(1.5 * yaw_error, -1.0, 1.0);
    out_.status = SolverStatus::solved;
    out_.source = CommandSource::optimal;
    return out_;
  }

 private:
  ControlResult out_{};
};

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
  EXPECT_LT(pd.metrics.min_clearance, 0.0);
  const FlightLog nmpc = fly(s, 3);
  EXPECT_FALSE(nmpc.metrics.failed()) << flight_summary(nmpc);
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
