// Determinism: the same inputs give bitwise-identical commands whatever the solver instance,
// the run and the thread (docs/reliability.md says what breaks it across builds).
#include <cstring>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/sim/soak.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

// The solver-level case (one controller fed a seeded sequence on the main thread and on two
// threads, Determinism.TwoSolversOnTwoThreadsGiveBitwiseIdenticalCommands) is in
// tests/solvers/test_rti_threads.cpp.

TEST(Determinism, SoakWithTheSameSeedOnTwoThreads) {
  SoakSettings s;
  s.steps = 2000;
  s.seed = 11;
  s.ipopt_fallback = false;  // CPU-time limited: load-dependent
  s.budget_us = 0.0;         // a wall-clock budget makes the fallback decision load-dependent
  SoakReport r1, r2;
  std::thread t1([&] { r1 = Soak(s).run(); });
  std::thread t2([&] { r2 = Soak(s).run(); });
  t1.join();
  t2.join();
  const SoakReport r0 = Soak(s).run();
  EXPECT_EQ(r0.fingerprint, r1.fingerprint);
  EXPECT_EQ(r1.fingerprint, r2.fingerprint);
  EXPECT_EQ(r0.faults, r2.faults);
  EXPECT_EQ(r0.violations, r2.violations);
  EXPECT_EQ(r0.recovery_steps, r2.recovery_steps);
  EXPECT_EQ(r0.source_counts, r2.source_counts);
}

}  // namespace
