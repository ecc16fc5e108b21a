// Determinism: the same inputs give bitwise-identical commands whatever the solver instance,
// the run and the thread (docs/reliability.md says what breaks it across builds).
#include <cstring>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/soak.hpp"
#include "sightline/solvers/rti_solver.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

// One controller fed a fixed, seeded sequence: noisy states along a slow drift, obstacle
// detections that move and change in number, a goal switch. Returns every command and status.
std::vector<double> drive(int steps) {
  const Scenario sc = default_scenario();
  RtiSettings rs;
  rs.ipopt_fallback = false;
  RtiSolver<PaperOcp> solver(make_scenario_ocp(sc), rs);
  PaperOcp& ocp = solver.ocp();
  Rng rng(42);
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(steps) * 6);
  M::State x = hover_state(Vector3(0.0, 0.0, 1.5));
  ocp.term<NavigationCost>().set_reference(hover_state(Vector3(3.0, 1.0, 2.0), 0.3));
  for (int k = 0; k < steps; ++k) {
    ocp.clear_obstacles();
    const int n = 1 + k / 50 % kMaxObstacles;
    for (int i = 0; i < n; ++i) {
      Obstacle o;
      o.position = Vector3(1.0 + i, 0.5 * i, 1.5) + 0.02 * Vector3(rng.normal(), rng.normal(), rng.normal());
      o.uncertainty = 0.02;
      ocp.add_obstacle(o);
    }
    if (k == steps / 2) ocp.term<NavigationCost>().set_reference(hover_state(Vector3(-2.0, 0.0, 1.0), -0.5));
    x[M::kPx] += 0.002;
    M::State xm = x;
    for (int i = 0; i < 9; ++i) xm[i] += 0.01 * rng.normal();
    if (k % 97 == 5) xm[M::kVz] = std::numeric_limits<double>::quiet_NaN();  // a failure path too
    solver.prepare();
    const auto& s = solver.feedback(xm);
    for (int i = 0; i < 4; ++i) out.push_back(s.command[i]);
    out.push_back(static_cast<double>(s.status));
    out.push_back(static_cast<double>(s.source));
  }
  return out;
}

bool bitwise_equal(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

TEST(Determinism, TwoSolversOnTwoThreadsGiveBitwiseIdenticalCommands) {
  const int steps = 600;
  const std::vector<double> here = drive(steps);
  std::vector<double> a, b;
  std::thread ta([&] { a = drive(steps); });
  std::thread tb([&] { b = drive(steps); });
  ta.join();
  tb.join();
  ASSERT_EQ(here.size(), static_cast<std::size_t>(steps) * 6);
  EXPECT_TRUE(bitwise_equal(here, a));
  EXPECT_TRUE(bitwise_equal(a, b));
}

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
