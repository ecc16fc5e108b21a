// The fault-injection soak, short: zero violations and bounded recovery over 20k control steps
// (6k in sanitizer builds), the same report for the same seed, and its settings' validation
// (docs/reliability.md). The soak flies the closed loop of any controller: the NMPC as an
// SQP, a user's PD controller that keeps the contract, and one that does not.
#include <cmath>
#include <limits>
#include <memory>

#include <gtest/gtest.h>

#include "sightline/sim/soak.hpp"
#include "support/pd_controller.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

#if defined(SIGHTLINE_SANITIZED)
// Sanitizer builds run about 10x slower (73 s for the 20k steps): fewer steps, the same checks.
constexpr int kShortSoakSteps = 6000;
constexpr int kRepeatSteps = 1000;
#else
constexpr int kShortSoakSteps = 20000;
constexpr int kRepeatSteps = 3000;
#endif

// The solver-level regression cases the soak found (SoakRegression.*) are in
// tests/solvers/test_rti_solver.cpp, next to the other RtiSolver tests.

TEST(Soak, ShortSoakHasNoViolationsAndBoundedRecovery) {
  SoakSettings s;
  s.steps = kShortSoakSteps;
  s.seed = 7;
  const SoakReport r = Soak(s).run();
  for (const auto& v : r.first_violations) ADD_FAILURE() << v;
  EXPECT_EQ(r.total_violations(), 0);
  EXPECT_EQ(r.steps, kShortSoakSteps);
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
  s.steps = kRepeatSteps;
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
  s.controller = [](const Scenario&) { return std::unique_ptr<Controller>(); };
  EXPECT_THROW(Soak{s}, InvalidArgument);
}

// The NMPC as an SQP of up to 3 iterations a step goes through the same checks.
TEST(Soak, TheSqpControllerKeepsTheContractToo) {
  SoakSettings s;
  s.steps = kRepeatSteps;
  s.seed = 5;
  s.ipopt_fallback = false;
  s.scenario.controller.iterations_per_step = 3;
  const SoakReport r = Soak(s).run();
  for (const auto& v : r.first_violations) ADD_FAILURE() << v;
  EXPECT_EQ(r.total_violations(), 0);
  EXPECT_GE(r.total_faults(), kRepeatSteps / 100);  // about 1 in 30 steps starts one
  EXPECT_GT(r.status_counts[static_cast<std::size_t>(SolverStatus::qp_failed)], 0);
}

SoakSettings pd_soak(bool careful) {
  SoakSettings s;
  s.steps = kShortSoakSteps;
  s.seed = 9;
  s.controller = [careful](const Scenario&) { return std::make_unique<sightline_test::PdController>(careful); };
  return s;
}

// A user's controller is soaked by the same loop; the faults that need a solver are not given.
TEST(Soak, AUsersControllerThatKeepsTheContractHasNoViolations) {
  const SoakReport r = Soak(pd_soak(true)).run();
  for (const auto& v : r.first_violations) ADD_FAILURE() << v;
  EXPECT_EQ(r.total_violations(), 0);
  EXPECT_EQ(r.steps, kShortSoakSteps);
  for (int k = 0; k < kSoakFaultKinds; ++k) {
    const auto kind = static_cast<SoakFault>(k);
    const bool solver = kind == SoakFault::tiny_budget || kind == SoakFault::qp_failure ||
                        kind == SoakFault::qp_and_fallback_failure;
    if (solver)
      EXPECT_EQ(r.faults[static_cast<std::size_t>(k)], 0) << to_string(kind);
    else
      EXPECT_GT(r.faults[static_cast<std::size_t>(k)], 0) << to_string(kind);
  }
  EXPECT_GT(r.status_counts[static_cast<std::size_t>(SolverStatus::invalid_input)], 0);
  EXPECT_EQ(r.fallback_need_us, 0.0);
}

// The PD controller without its checks passes a NaN estimate through to its command, and
// accepts a NaN detection: the soak names both.
TEST(Soak, ACarelessControllerIsCaught) {
  const SoakReport r = Soak(pd_soak(false)).run();
  EXPECT_GT(r.violations[static_cast<std::size_t>(SoakViolation::non_finite_command)], 0);
  EXPECT_GT(r.violations[static_cast<std::size_t>(SoakViolation::wrong_status)], 0);
  EXPECT_GT(r.violations[static_cast<std::size_t>(SoakViolation::setter_accepted)], 0);
  EXPECT_EQ(r.violations[static_cast<std::size_t>(SoakViolation::exception)], 0);
}

}  // namespace
