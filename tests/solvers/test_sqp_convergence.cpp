// solve() against Ipopt on the solver's random test set (tests/support/random_start.hpp;
// docs/solver.md, section 5b): the convergence rate of the exact-Hessian SQP on the
// instances Ipopt solves, its iterations, and its objective against Ipopt's, with an Ipopt
// restart from the SQP's point deciding where the two found different local minima.
#include "support/allocation_counter.hpp"  // first: before anything includes Eigen
#include "support/random_start.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include <fmt/core.h>

#include "sightline/solvers/ipopt_solver.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {
namespace {

using Solver = SqpSolver<PaperOcp>;
using State = QuadrotorModel::State;
using Input = QuadrotorModel::Input;

/// Ipopt with the exact Hessian from hover at x0 (the SQP's own start), or from (xs, us).
IpoptResult ipopt_solve(const IpoptSettings& is, const PaperOcp& ocp, const State& x0,
                        const std::vector<State>& xs = {}, const std::vector<Input>& us = {}) {
  OcpNlp<PaperOcp> nlp(ocp, x0, xs, us);
  nlp.set_hessian(HessianModel::exact);
  IpoptSolver ipopt(is);
  return ipopt.solve(nlp);
}

IpoptSettings cold_ipopt() {
  IpoptSettings is;
  is.tolerance = 1e-9;
  return is;
}

/// The restart that checks the SQP's point: a small first barrier parameter and bound push,
/// so that Ipopt starts where it is given instead of first moving to the central path (from
/// which it can reach another minimum even when started at one).
IpoptSettings restart_ipopt() {
  IpoptSettings is = cold_ipopt();
  is.mu_init = 1e-9;
  is.bound_push = 1e-9;
  return is;
}

bool relatively_equal(double a, double b, double tol) { return std::abs(a - b) <= tol * std::max(std::abs(a), std::abs(b)); }

// ---- the reproduction of docs/solver.md: hovering level at the default goal, only the yaw
// turned away from the target

struct TurnedAway {
  PaperOcp ocp = make_paper_ocp();
  State x0;
  explicit TurnedAway(double yaw) {
    const State goal = sightline_test::random_start_goal();
    ocp.term<NavigationCost>().set_reference(goal);
    ocp.set_target(Vector3(10.0, 0.0, 1.0));
    x0 = goal;
    x0[8] = yaw;
  }
};

class SqpTurnedAway : public ::testing::TestWithParam<double> {};

TEST_P(SqpTurnedAway, ConvergesInFewIterationsNotWorseThanIpopt) {
  const TurnedAway p(GetParam());
  Solver s(p.ocp);
  const auto& r = s.solve(p.x0);
  ASSERT_EQ(r.status, SolverStatus::solved) << "stationarity " << r.stationarity;
  EXPECT_LE(r.sqp_iterations, 30);
  EXPECT_LT(r.stationarity, 1e-6);
  EXPECT_LT(r.defect, 1e-6);
  const IpoptResult ip = ipopt_solve(cold_ipopt(), p.ocp, p.x0);
  ASSERT_EQ(ip.status, IpoptStatus::solved) << ip.message;
  // Not worse than Ipopt's (at yaw 3.0 the SQP's minimum is 3 % lower: it turns the other way).
  EXPECT_LE(r.objective, ip.objective * (1.0 + 1e-6)) << "Ipopt " << ip.objective;
  RecordProperty("sqp_iterations", r.sqp_iterations);
  RecordProperty("ipopt_iterations", ip.iterations);
}

INSTANTIATE_TEST_SUITE_P(Yaw, SqpTurnedAway, ::testing::Values(1.0, 1.5, 2.0, 3.0));

TEST(SqpConvergence, ConvexifiesWhereTheExactHessianIsIndefinite) {
  // Yaw 2.0: the exact Hessian is indefinite along the saturated yaw rate at every iterate.
  // Convexified, the SQP converges; taking Gauss-Newton instead, it does not within 200 QPs.
  const TurnedAway p(2.0);
  Solver convexified(p.ocp);
  const auto& a = convexified.solve(p.x0);
  EXPECT_EQ(a.status, SolverStatus::solved);
  EXPECT_GT(a.convexified_hessians, 0);
  RtiSettings rs;
  rs.convexification.method = Convexification::gauss_newton;
  Solver replaced(p.ocp, rs);
  const auto& b = replaced.solve(p.x0);
  EXPECT_EQ(b.status, SolverStatus::max_iterations);
  EXPECT_EQ(b.convexified_hessians, 0);
  EXPECT_GT(b.gauss_newton_fallbacks, 100);
}

TEST(SqpConvergence, ConvexifyingSolveDoesNotAllocate) {
  const TurnedAway p(2.0);
  Solver s(p.ocp);
  s.solve(p.x0);  // first call: initialisation
  s.reset(p.x0);
  sightline_test::AllocationCounter counter;
  const auto& r = s.solve(p.x0);
  counter.stop();
  EXPECT_EQ(r.status, SolverStatus::solved);
  EXPECT_GT(r.convexified_hessians, 0);
  EXPECT_EQ(counter.all(), 0);
}

TEST(SqpConvergence, MonotoneLineSearchStallsWhereTheNonMonotoneOneConverges) {
  // Seed 1039 (heading 2.85 rad off, no box): with memory 1 the full steps near the solution
  // are cut to 2^-11 every other iteration and 200 QPs end far from converged.
  const auto in = sightline_test::random_start(1039);
  Solver nonmonotone(in.ocp);
  EXPECT_EQ(nonmonotone.solve(in.x0).status, SolverStatus::solved);
  RtiSettings rs;
  rs.line_search.memory = 1;
  Solver monotone(in.ocp, rs);
  EXPECT_EQ(monotone.solve(in.x0).status, SolverStatus::max_iterations);
}

// ---- the random set

struct Outcome {
  bool ipopt = false, sqp = false, other_minimum = false;
  int sqp_iterations = 0, ipopt_iterations = 0;
  double sqp_objective = 0.0, ipopt_objective = 0.0;
};

Outcome run(const sightline_test::RandomStart& in) {
  Outcome o;
  const IpoptResult ip = ipopt_solve(cold_ipopt(), in.ocp, in.x0);
  o.ipopt = ip.status == IpoptStatus::solved;
  o.ipopt_iterations = ip.iterations;
  o.ipopt_objective = ip.objective;
  Solver s(in.ocp);
  const auto& r = s.solve(in.x0);
  o.sqp = r.status == SolverStatus::solved;
  o.sqp_iterations = r.sqp_iterations;
  o.sqp_objective = r.objective;
  if (o.ipopt && o.sqp && r.objective > ip.objective + 1e-6 * std::abs(ip.objective)) {
    // Worse than Ipopt: another local minimum if Ipopt, restarted at the SQP's point, stays.
    const IpoptResult again = ipopt_solve(restart_ipopt(), in.ocp, in.x0, s.states(), s.inputs());
    o.other_minimum = again.status == IpoptStatus::solved && relatively_equal(again.objective, r.objective, 1e-6);
  }
  return o;
}

/// SIGHTLINE_CONVERGENCE_INSTANCES overrides the 200, for a larger set by hand; every CI pass,
/// the sanitizer one included, runs the 200 (6.5 s in the normal build, 86 s under ASan+UBSan).
int instances() {
  const char* e = std::getenv("SIGHTLINE_CONVERGENCE_INSTANCES");
  return e ? std::max(1, std::atoi(e)) : 200;
}

TEST(SqpConvergence, RandomStartsConvergeWhereIpoptDoes) {
  const int n = instances();
  int ipopt_solved = 0, both = 0, not_worse = 0, better = 0, other = 0;
  std::vector<int> its, ipopt_its;
  std::string failed, others, worse;
  for (int i = 0; i < n; ++i) {
    const unsigned seed = 1000 + static_cast<unsigned>(i);
    const auto in = sightline_test::random_start(seed);
    const Outcome o = run(in);
    if (!o.ipopt) continue;
    ++ipopt_solved;
    ipopt_its.push_back(o.ipopt_iterations);
    if (!o.sqp) {
      failed += fmt::format(" {}", seed);
      continue;
    }
    ++both;
    its.push_back(o.sqp_iterations);
    const double excess = o.sqp_objective / o.ipopt_objective - 1.0;
    if (excess < -1e-6) ++better;
    if (excess <= 1e-6) {
      ++not_worse;
    } else if (o.other_minimum) {
      ++other;
      others += fmt::format(" {}({:+.2g})", seed, excess);
    } else {
      worse += fmt::format(" {}({:+.2g})", seed, excess);
    }
  }
  std::sort(its.begin(), its.end());
  std::sort(ipopt_its.begin(), ipopt_its.end());
  const auto median = [](const std::vector<int>& v) { return v.empty() ? -1 : v[v.size() / 2]; };
  const std::string summary = fmt::format(
      "{} instances; Ipopt solved {}; the SQP solved {} of those ({:.1f} %), median {} QPs (Ipopt: {} "
      "iterations); of the {} both solved, the SQP's objective is not worse on {} ({:.1f} %; lower on {}), "
      "worse at another local minimum on {}\n  not converged:{}\n  other minima:{}\n  worse, not shown to "
      "be another minimum:{}",
      n, ipopt_solved, both, 100.0 * both / std::max(1, ipopt_solved), median(its), median(ipopt_its), both,
      not_worse, 100.0 * not_worse / std::max(1, both), better, other, failed, others, worse);
  fmt::print("{}\n", summary);
  RecordProperty("summary", summary);
  EXPECT_GE(both, 0.98 * ipopt_solved);
  EXPECT_LE(median(its), 20);
  EXPECT_GE(not_worse, 0.95 * both);
  EXPECT_EQ(not_worse + other, both) << "an SQP solution worse than Ipopt's is not another local minimum";
}

}  // namespace
}  // namespace sightline
