// The fault-injection soak, short: zero violations and bounded recovery over 20k control steps,
// and the regression cases it found (docs/reliability.md).
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/soak.hpp"
#include "sightline/solvers/rti_solver.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

TEST(Soak, ShortSoakHasNoViolationsAndBoundedRecovery) {
  SoakSettings s;
  s.steps = 20000;
  s.seed = 7;
  const SoakReport r = Soak(s).run();
  for (const auto& v : r.first_violations) ADD_FAILURE() << v;
  EXPECT_EQ(r.total_violations(), 0);
  EXPECT_EQ(r.steps, 20000);
  for (int k = 0; k < kSoakFaultKinds; ++k)
    EXPECT_GT(r.faults[static_cast<std::size_t>(k)], 0) << to_string(static_cast<SoakFault>(k));
  EXPECT_LE(r.recovery_worst(), s.recovery_bound);
  // One recovery per fault (the last one may still be active when the soak ends).
  const auto n = static_cast<std::int64_t>(r.recovery_steps.size());
  EXPECT_TRUE(n == r.total_faults() || n + 1 == r.total_faults()) << n << " of " << r.total_faults();
  // Every failure path was taken: plan, solved, invalid input, failed QPs.
  EXPECT_GT(r.source_counts[static_cast<std::size_t>(CommandSource::previous_plan)], 0);
  EXPECT_GT(r.status_counts[static_cast<std::size_t>(SolverStatus::invalid_input)], 0);
  EXPECT_GT(r.status_counts[static_cast<std::size_t>(SolverStatus::qp_failed)], 0);
  EXPECT_GT(r.status_counts[static_cast<std::size_t>(SolverStatus::solved)], r.steps / 2);
}

TEST(Soak, SameSeedSameReport) {
  SoakSettings s;
  s.steps = 3000;
  s.seed = 3;
  s.ipopt_fallback = false;  // its CPU-time limit makes it depend on the machine's load
  const SoakReport a = Soak(s).run(), b = Soak(s).run();
  EXPECT_EQ(a.fingerprint, b.fingerprint);
  EXPECT_EQ(a.faults, b.faults);
  EXPECT_EQ(a.recovery_steps, b.recovery_steps);
  EXPECT_EQ(a.status_counts, b.status_counts);
  EXPECT_EQ(a.rescues, b.rescues);
  EXPECT_EQ(soak_csv(a).substr(0, soak_csv(a).find("step_us")), soak_csv(b).substr(0, soak_csv(b).find("step_us")));
  s.seed = 4;
  EXPECT_NE(Soak(s).run().fingerprint, a.fingerprint);
}

TEST(Soak, RejectsBadSettings) {
  SoakSettings s;
  s.steps = 0;
  EXPECT_THROW(Soak{s}, InvalidArgument);
  s = SoakSettings{};
  s.fault_rate = 1.5;
  EXPECT_THROW(Soak{s}, InvalidArgument);
  s = SoakSettings{};
  s.scenario.controller.iterations_per_step = 3;
  EXPECT_THROW(Soak{s}, InvalidArgument);
}

// ---- Regression cases found by the soak ----

RtiSolver<PaperOcp> make_solver(const RtiSettings& rs = {}) {
  return RtiSolver<PaperOcp>(make_scenario_ocp(default_scenario()), rs);
}

bool normal(const RtiSummary<4>& s) { return s.status == SolverStatus::solved && s.source == CommandSource::optimal; }

// A finite but absurd estimate (1e20) moved the trajectory there; every later QP had
// non-finite data and the solver stayed on qp_failed for good.
TEST(SoakRegression, AbsurdStateIsInvalidInput) {
  auto solver = make_solver();
  const M::State x = hover_state(Vector3(0.0, 0.0, 1.0));
  for (int i = 0; i < 5; ++i) {
    solver.prepare();
    ASSERT_TRUE(normal(solver.feedback(x)));
  }
  M::State bad = x;
  bad[M::kVx] = 1e20;
  solver.prepare();
  const auto& s = solver.feedback(bad);
  EXPECT_EQ(s.status, SolverStatus::invalid_input);
  EXPECT_EQ(s.source, CommandSource::previous_plan);
  solver.prepare();
  EXPECT_TRUE(normal(solver.feedback(x)));
}

// With the limit lifted, an absurd roll (1e200) reached the QP; its data at the trajectory it
// left behind was non-finite and, the trajectory being finite, the solver kept it: ~100 steps
// of qp_failed. A QP failing on its data now restarts from hover at x0.
TEST(SoakRegression, RecoversWhenAnAbsurdStateGetsThroughTheLimit) {
  RtiSettings rs;
  rs.state_limit = 1e308;  // let the garbage in: recovery must still happen
  rs.ipopt_fallback = false;
  auto solver = make_solver(rs);
  for (const BoxObstacle& b : default_scenario().obstacles) {
    Obstacle o;
    o.position = b.center;
    o.size = b.size;
    solver.ocp().add_obstacle(o);
  }
  const M::State x = hover_state(Vector3(0.0, 0.0, 1.0));
  for (int i = 0; i < 5; ++i) {
    solver.prepare();
    ASSERT_TRUE(normal(solver.feedback(x)));
  }
  M::State bad = x;
  bad[M::kRoll] = 1e200;
  solver.prepare();
  EXPECT_TRUE(solver.feedback(bad).command.allFinite());
  int steps = 0;
  for (; steps < 3; ++steps) {
    solver.prepare();
    const auto& t = solver.feedback(x);
    ASSERT_TRUE(t.command.allFinite());
    if (normal(t)) break;
  }
  EXPECT_LT(steps, 3) << "still " << to_string(solver.summary().status) << " after 3 steps";
}

TEST(SoakRegression, TargetExactlyAtTheCameraCentre) {
  auto solver = make_solver();
  const M::State x = hover_state(Vector3::Zero());  // R_WB = I exactly: p_CL = 0 exactly
  solver.ocp().clear_obstacles();
  solver.ocp().set_target(solver.ocp().term<PerceptionCost>().params().camera.p_BC);
  solver.reset(x);
  solver.prepare();
  const auto& s = solver.feedback(x);
  EXPECT_TRUE(s.command.allFinite());
  // The projection's singular point gave a NaN cost and qp_failed on every step; now the
  // perception residual is zero there and the QP solves.
  EXPECT_TRUE(normal(s)) << to_string(s.status) << ", QP " << to_string(s.qp_status);
  solver.ocp().set_target(Vector3(10.0, 0.0, 1.0));
  int steps = 0;
  for (; steps < 5 && !normal(solver.summary()); ++steps) {
    solver.prepare();
    ASSERT_TRUE(solver.feedback(x).command.allFinite());
  }
  EXPECT_TRUE(normal(solver.summary()));
}

TEST(SoakRegression, InjectedFailuresTakeTheFallbackChain) {
  RtiSettings rs;
  rs.ipopt_fallback = false;
  auto solver = make_solver(rs);
  const M::State x = hover_state(Vector3(0.0, 0.0, 1.0));
  solver.prepare();
  ASSERT_TRUE(normal(solver.feedback(x)));
  solver.inject_failures(2);
  for (int i = 0; i < 2; ++i) {
    solver.prepare();
    const auto& s = solver.feedback(x);
    EXPECT_EQ(s.status, SolverStatus::qp_failed);
    EXPECT_EQ(s.qp_status, QpStatus::max_iterations);
    EXPECT_EQ(s.source, CommandSource::previous_plan);
  }
  solver.prepare();
  EXPECT_TRUE(normal(solver.feedback(x)));
  EXPECT_THROW(solver.set_time_budget_us(-1.0), InvalidArgument);
  EXPECT_THROW(solver.set_time_budget_us(std::numeric_limits<double>::quiet_NaN()), InvalidArgument);
  rs.state_limit = 0.0;
  EXPECT_THROW(make_solver(rs), InvalidArgument);
}

#if SIGHTLINE_HAS_IPOPT
TEST(SoakRegression, FallbackSkippedWhenTheBudgetCannotHoldIt) {
  RtiSettings rs;
  rs.ipopt_fallback = true;
  auto solver = make_solver(rs);
  // Construction timed two short fallback solves: the budget check has figures from the start.
  EXPECT_GT(solver.fallback_need_us(), 0.0);
  const M::State x = hover_state(Vector3(0.0, 0.0, 1.0));
  solver.prepare();
  ASSERT_TRUE(normal(solver.feedback(x)));
  solver.set_time_budget_us(1.0);  // far below what the fallback needs
  solver.inject_failures(1);
  solver.prepare();
  EXPECT_EQ(solver.feedback(x).source, CommandSource::previous_plan);
  EXPECT_EQ(solver.fallback_solves(), 0);
  solver.inject_failures(1, 1);  // no budget, but the fallback is forced to fail
  solver.set_time_budget_us(0.0);
  solver.prepare();
  EXPECT_EQ(solver.feedback(x).source, CommandSource::previous_plan);
  EXPECT_EQ(solver.fallback_solves(), 0);
  // A budget that holds it: Ipopt runs (whether it converges within its CPU-time limit
  // depends on the machine, so only the attempt and a sane command are checked).
  solver.set_time_budget_us(1e9);
  solver.inject_failures(1);
  solver.prepare();
  const auto& sum = solver.feedback(x);
  EXPECT_EQ(solver.fallback_solves(), 1);
  EXPECT_TRUE(sum.source == CommandSource::fallback_solver || sum.source == CommandSource::previous_plan);
  EXPECT_TRUE(sum.command.allFinite());
}

TEST(SoakRegression, NoFallbackNothingToTime) {
  RtiSettings rs;
  rs.ipopt_fallback = false;
  EXPECT_EQ(make_solver(rs).fallback_need_us(), 0.0);
}
#endif

}  // namespace
