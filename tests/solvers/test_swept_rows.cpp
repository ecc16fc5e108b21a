// The swept distance rows (ObstacleDistanceSettings::sweep) on the paper's problem: the SQP
// converged with them matches Ipopt on the same NLP, and a plan that the node rows let pass
// through an obstacle between two nodes is kept outside by the swept rows.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include "sightline/config.hpp"
#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#endif
#include "support/paper_instance.hpp"

namespace {

using namespace sightline;
using M = QuadrotorModel;

using Instance = sightline_test::PaperInstance;

/// The shared test instance (tests/support/paper_instance.hpp), with or without swept rows.
Instance instance(unsigned seed, int obstacles, bool sweep, double jump_scale = 1.0) {
  PaperProblemSettings ps;
  ps.obstacles.sweep = sweep;
  return sightline_test::paper_instance(seed, obstacles, ps, jump_scale);
}

/// Smallest d'Wd - d_min of a plan over obstacles, sampled every 5 ms along the true motion
/// (RK4 of the model from node to node under the plan's inputs).
double worst_between_nodes(const PaperOcp& ocp, const std::vector<M::State>& xs, const std::vector<M::Input>& us) {
  const ObstacleSet& obs = ocp.environment().obstacles;
  const Rk4<M> rk;
  double worst = kInf;
  const int sub = 40;
  for (int k = 0; k < ocp.horizon(); ++k) {
    M::State x = xs[static_cast<std::size_t>(k)];
    for (int j = 1; j <= sub; ++j) {
      M::State next;
      rk.integrate(ocp.model(), x, us[static_cast<std::size_t>(k)], ocp.dt() / sub, next);
      x = next;
      const double t = ocp.dt() * (k + static_cast<double>(j) / sub);
      for (int i = 0; i < obs.size(); ++i) {
        const Vector3 d = x.head<3>() - obs.predicted_position(i, t);
        worst = std::min(worst, d.dot(obs.weights(i).cwiseProduct(d)) - obs[i].d_min);
      }
    }
  }
  return worst;
}

TEST(SweptRows, ConvergedSolutionMatchesIpopt) {
#if !SIGHTLINE_HAS_IPOPT
  GTEST_SKIP() << "built without Ipopt";
#else
  // Gauss-Newton SQP converges linearly when a non-convex distance row is active; on some
  // instances of this family both it and Ipopt (given the same Gauss-Newton Hessian) stall
  // near 1e-4 stationarity (docs/solver.md). Where Ipopt converges, the SQP must agree.
#if defined(SIGHTLINE_SANITIZED)
  // Sanitizer builds run about 10x slower (94 s here for all eight): the first seed of each
  // obstacle count, both of which converge. The normal build checks all eight.
  constexpr unsigned kSeeds = 1;
  constexpr int kMustMatch = 2;
#else
  constexpr unsigned kSeeds = 4;
  constexpr int kMustMatch = 6;
#endif
  int matched = 0;
  for (int obstacles : {1, 3}) {
    for (unsigned seed = 1; seed <= kSeeds; ++seed) {
      const Instance in = instance(100 * obstacles + seed, obstacles, true);
      RtiSettings rs;
      rs.tolerance = 1e-7;
      rs.max_iterations = 600;
      SqpSolver<PaperOcp> sqp(in.ocp, rs);
      const auto s = sqp.solve(in.x0);
      IpoptSettings is;
      is.tolerance = 1e-10;
      is.acceptable_tolerance = 1e-9;
      is.mu_strategy = IpoptMuStrategy::adaptive;
      is.max_iterations = 1000;  // converging instances take < 700; stalling ones would run to 3000
      IpoptSolver ipopt(is);
      // From the SQP's solution: the problem is non-convex, a common start may pick another side.
      OcpNlp<PaperOcp> nlp(in.ocp, in.x0, sqp.states(), sqp.inputs());
      const IpoptResult r = ipopt.solve(nlp);
      if (!r.converged()) continue;
      ASSERT_EQ(s.status, SolverStatus::solved) << "Ipopt converged, the SQP not: obstacles " << obstacles
                                                << " seed " << seed << " stationarity " << s.stationarity;
      EXPECT_LT(s.constraint_violation, 1e-6);
      EXPECT_NEAR(s.objective, r.objective, 1e-6 * std::abs(r.objective)) << obstacles << " " << seed;
      ++matched;
    }
  }
  EXPECT_GE(matched, kMustMatch) << "most instances converge";
#endif
}

TEST(SweptRows, KeepThePlanOutOfTheEllipsoidBetweenNodes) {
  // Hard rows, converged plans: the node rows alone let some plans cut through an ellipsoid
  // between nodes; the swept rows keep every plan (nearly) outside along its true motion.
  double worst_nodes = kInf, worst_swept = kInf;
  for (unsigned seed = 1; seed <= 4; ++seed) {
    for (bool sweep : {false, true}) {
      Instance in = instance(300 + seed, 3, sweep, 2.5);  // 6-10 m: fast past the posts
      in.ocp.term<ObstacleDistance>().set_mode(ConstraintMode::hard, SlackPenalty{});
      RtiSettings rs;
      rs.tolerance = 1e-6;
      rs.max_iterations = 600;
      SqpSolver<PaperOcp> sqp(in.ocp, rs);
      const auto s = sqp.solve(in.x0);
      ASSERT_TRUE(s.status == SolverStatus::solved || s.status == SolverStatus::max_iterations)
          << to_string(s.status);
      const double w = worst_between_nodes(in.ocp, sqp.states(), sqp.inputs());
      (sweep ? worst_swept : worst_nodes) = std::min(sweep ? worst_swept : worst_nodes, w);
    }
  }
  fmt::print("worst d'Wd - d_min between nodes: node rows {:.3f}, swept rows {:.3f}\n", worst_nodes, worst_swept);
  EXPECT_LT(worst_nodes, -0.05) << "node rows alone: a plan cuts through between nodes";
  EXPECT_GT(worst_swept, -0.05) << "swept rows: at most the curvature of the motion inside";
  EXPECT_GT(worst_swept, worst_nodes + 0.05);
}

}  // namespace
