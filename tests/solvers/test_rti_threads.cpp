// The RTI solver on several threads (issue: the OCP and its solvers): two instances running at
// once give the commands each gives alone, bitwise. Its own binary so that the ThreadSanitizer
// pass (cmake/quickstart.sh) builds these cases without the rest of test_rti_solver.
#include "support/paper_instance.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <thread>
#include <vector>

#include "sightline/models/rk4.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {
namespace {

using M = QuadrotorModel;
using Input = M::Input;
using Solver = RtiSolver<PaperOcp>;

/// Flies the model itself at 100 Hz with one RTI per step; returns the commands.
std::vector<Input> fly(Solver& rti, M::State x, int steps) {
  std::vector<Input> commands;
  commands.reserve(static_cast<std::size_t>(steps));
  const Rk4<M> plant;
  const M model;
  for (int i = 0; i < steps; ++i) {
    const Input u = rti.feedback(x).command;
    rti.prepare();
    commands.push_back(u);
    plant.integrate(model, x, u, 0.01, x);
  }
  return commands;
}

TEST(RtiSolver, TwoInstancesOnTwoThreadsMatchSequentialRuns) {
  const auto a = sightline_test::paper_instance(21, 3), b = sightline_test::paper_instance(22, 1);
  Solver sa(a.ocp), sb(b.ocp);
  const auto ref_a = fly(sa, a.x0, 200);
  const auto ref_b = fly(sb, b.x0, 200);
  std::vector<Input> ta, tb;
  std::thread t1([&] {
    Solver s(a.ocp);
    ta = fly(s, a.x0, 200);
  });
  std::thread t2([&] {
    Solver s(b.ocp);
    tb = fly(s, b.x0, 200);
  });
  t1.join();
  t2.join();
  EXPECT_EQ(ta, ref_a);
  EXPECT_EQ(tb, ref_b);
}

// ---- Determinism (docs/reliability.md; the soak-level cases are in tests/sim/test_determinism.cpp) ----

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

}  // namespace
}  // namespace sightline
