// The soft minimum-distance rows at the scenarios' penalty (l1 = 3e3, l2 = 3e2; issue 29,
// lever 0): an L1 penalty makes a soft row exact when l1 exceeds the row's multiplier, so where
// the hard problem is feasible the soft one takes no slack and has the hard one's solution;
// where it is not (the vehicle already inside an ellipsoid), the soft problem still solves, the
// slack holds exactly the violation that no plan can undo, and the plan leaves the ellipsoid.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {
namespace {

using State = QuadrotorModel::State;

constexpr SlackPenalty kScenarioPenalty{3e3, 3e2};  // ControllerTuning::obstacle_penalty

PaperOcp pole_problem(ConstraintMode mode, const Vector3& pole_at) {
  PaperProblemSettings ps;
  ps.obstacles.mode = mode;
  ps.obstacles.penalty = kScenarioPenalty;
  ps.obstacles.sweep = true;
  PaperOcp ocp = make_paper_ocp(ps);
  ocp.term<NavigationCost>().set_reference(hover_state(Vector3(4.0, 0.0, 1.5)));
  ocp.set_target(Vector3(6.0, 0.0, 1.0));
  Obstacle pole;
  pole.position = pole_at;
  pole.size = Vector3(0.15, 0.15, 4.0);
  pole.uncertainty = 0.02;
  ocp.set_obstacles(std::span<const Obstacle>(&pole, 1));
  return ocp;
}

RtiSettings converged() {
  RtiSettings rs;
  rs.tolerance = 1e-8;
  rs.max_iterations = 100;
  rs.ipopt_fallback = false;
  return rs;
}

TEST(ExactPenalty, WhereTheHardRowsHoldTheSoftOnesTakeNoSlackAndTheSameSolution) {
  // A pole beside the straight line from hover to the goal: the plan must bend around it.
  const State x0 = hover_state(Vector3(0.0, 0.0, 1.5));
  const Vector3 pole(2.0, 0.3, 2.0);
  SqpSolver<PaperOcp> hard(pole_problem(ConstraintMode::hard, pole), converged());
  SqpSolver<PaperOcp> soft(pole_problem(ConstraintMode::soft, pole), converged());
  const auto h = hard.solve(x0);
  ASSERT_EQ(h.status, SolverStatus::solved);
  // The rows are active: the pole is in the way, the multipliers are not zero...
  const double y_max = hard.qp_results().y_row.cwiseAbs().maxCoeff();
  EXPECT_GT(y_max, 1e-3);
  // ... and below the penalty's l1: the condition that makes the penalty exact.
  EXPECT_LT(y_max, kScenarioPenalty.l1);
  const auto s = soft.solve(x0);
  ASSERT_EQ(s.status, SolverStatus::solved);
  EXPECT_LT(s.max_slack, 1e-8);
  double dx = 0.0;
  for (std::size_t k = 0; k < hard.states().size(); ++k)
    dx = std::max(dx, (hard.states()[k] - soft.states()[k]).cwiseAbs().maxCoeff());
  EXPECT_LT(dx, 1e-5);
  EXPECT_NEAR(s.objective, h.objective, 1e-6 * std::abs(h.objective));
}

TEST(ExactPenalty, WhereNoPlanCanHoldTheRowsTheSlackTakesTheViolationAndThePlanLeaves) {
  // The vehicle hovers 0.25 m from the pole's axis: inside the ellipsoid (its centre's
  // distance is fixed at the first node), outside the pole itself.
  const Vector3 pole(0.0, 0.25, 2.0);
  const State x0 = hover_state(Vector3(0.0, 0.0, 1.5));
  PaperOcp probe = pole_problem(ConstraintMode::soft, pole);
  const double row0 = probe.environment().obstacles.weights(0).cwiseProduct(x0.head<3>() - pole).dot(x0.head<3>() - pole);
  ASSERT_LT(row0, 1.0) << "the start must be inside the ellipsoid";

  SqpSolver<PaperOcp> hard(pole_problem(ConstraintMode::hard, pole), converged());
  const auto h = hard.solve(x0);
  EXPECT_NE(h.status, SolverStatus::solved);  // the hard QP cannot hold the first node's row
  EXPECT_TRUE(h.command.allFinite());

  SqpSolver<PaperOcp> soft(std::move(probe), converged());
  const auto s = soft.solve(x0);
  ASSERT_EQ(s.status, SolverStatus::solved);
  EXPECT_TRUE(s.command.allFinite());
  // The largest slack is about the first node's violation, which no input changes (the next
  // node, 0.2 s on, can barely have moved away yet).
  EXPECT_GE(s.max_slack, 1.0 - row0 - 1e-6);
  EXPECT_LE(s.max_slack, 1.0 - row0 + 0.01);
  // The plan leaves the ellipsoid: the last node's row holds.
  const Vector3 d = soft.states().back().head<3>() - pole;
  EXPECT_GT(soft.ocp().environment().obstacles.weights(0).cwiseProduct(d).dot(d), 1.0);
}

}  // namespace
}  // namespace sightline
