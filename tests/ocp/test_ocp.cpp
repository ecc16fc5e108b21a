// The generic Ocp on a problem that is not the paper's: a planar double integrator with library
// tracking costs and a user-written keep-out constraint (no rows_in_use, no closed-form
// curvature: Ocp counts and differences its rows itself), solved by the SQP and by Ipopt; and
// the paper's problem as a composition of the same parts.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <string_view>

#include "sightline/config.hpp"
#include "sightline/costs/tracking_cost.hpp"
#include "sightline/ocp/ocp.hpp"
#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/solvers/rti_solver.hpp"
#include "sightline/solvers/sqp_solver.hpp"
#include "support/overfull_rows.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#endif

namespace sightline {
namespace {

/// x = (p_x, p_y, v_x, v_y), u = (a_x, a_y).
struct PlanarIntegrator {
  static constexpr int nx = 4, nu = 2;
  using State = Vector<4>;
  using Input = Vector<2>;
  using StateJacobian = Matrix<4, 4>;
  using InputJacobian = Matrix<4, 2>;
  void dynamics(const State& x, const Input& u, State& xd) const { xd << x[2], x[3], u[0], u[1]; }
  void dynamics(const State& x, const Input& u, State& xd, StateJacobian& A, InputJacobian& B) const {
    dynamics(x, u, xd);
    A.setZero();
    A(0, 2) = A(1, 3) = 1.0;
    B.setZero();
    B(2, 0) = B(3, 1) = 1.0;
  }
};

/// |p - c|^2 >= r^2 around one centre, hard or soft.
struct KeepOut {
  static constexpr int max_rows = 1, max_slacks = 1, max_two_sided_rows = 0;
  Vector2 centre{1.5, 0.05};
  double radius = 0.6;
  bool soft = false;
  SlackPenalty penalty{1e3, 1e2};
  std::string_view name() const { return "keep_out"; }
  const SlackPenalty& slack_penalty() const { return penalty; }
  int slacks_in_use() const { return soft ? 1 : 0; }
  template <class Rows>
  void append_rows(const NodeContext&, const Vector<4>& x, Rows& rows, int slack_offset, bool jacobian) const {
    const Vector2 d = x.head<2>() - centre;
    const int r = rows.add(d.squaredNorm(), radius * radius, kInf, soft ? slack_offset : -1);
    if (jacobian) {
      rows.J.row(r).setZero();
      rows.J.template block<1, 2>(r, 0) = 2.0 * d.transpose();
    }
  }
};

/// |v|^2 <= v_max^2: a second constraint term, so that rows and slacks are concatenated.
struct SpeedLimit {
  static constexpr int max_rows = 1, max_slacks = 1, max_two_sided_rows = 0;
  double v_max = 1.2;
  SlackPenalty penalty{5e2, 1e1};
  std::string_view name() const { return "speed_limit"; }
  const SlackPenalty& slack_penalty() const { return penalty; }
  int slacks_in_use() const { return 1; }
  template <class Rows>
  void append_rows(const NodeContext&, const Vector<4>& x, Rows& rows, int slack_offset, bool jacobian) const {
    const int r = rows.add(x.tail<2>().squaredNorm(), -kInf, v_max * v_max, slack_offset);
    if (jacobian) {
      rows.J.row(r).setZero();
      rows.J.template block<1, 2>(r, 2) = 2.0 * x.tail<2>().transpose();
    }
  }
};

using Goal = StateTrackingCost<4, 2>;
using Effort = InputTrackingCost<4, 2>;
using PlanarOcp = Ocp<PlanarIntegrator, Goal, KeepOut, Effort, SpeedLimit>;

static_assert(PlanarOcp::max_rows == 2 && PlanarOcp::max_slacks == 2 && PlanarOcp::max_two_sided_rows == 0);
static_assert(PaperOcp::max_rows == kMaxObstacles + 2 && PaperOcp::max_slacks == kMaxObstacles + 2 &&
              PaperOcp::max_two_sided_rows == 2);
static_assert(Ocp<PlanarIntegrator, Goal>::max_slacks == 1, "no constraint term: one slack, never in use");

PlanarOcp planar_problem(bool soft) {
  OcpSettings<PlanarIntegrator> os;
  os.horizon = 15;
  os.dt = 0.2;
  os.u_lb = Vector<2>::Constant(-2.0);
  os.u_ub = Vector<2>::Constant(2.0);
  KeepOut keep_out;
  keep_out.soft = soft;
  PlanarOcp ocp(PlanarIntegrator{},
                {Goal("goal", Vector<4>(1.0, 1.0, 0.1, 0.1).asDiagonal(), Vector<4>(50.0, 50.0, 5.0, 5.0).asDiagonal()),
                 keep_out, Effort("effort", Matrix<2, 2>::Identity() * 0.1, Vector<2>::Zero()), SpeedLimit{}},
                os);
  ocp.term<Goal>().set_reference(Vector<4>(3.0, 0.0, 0.0, 0.0));
  return ocp;
}

TEST(Ocp, ConstraintTermsConcatenateTheirRowsAndSlacks) {
  for (bool soft : {false, true}) {
    const PlanarOcp ocp = planar_problem(soft);
    PlanarOcp::Rows rows;
    const Vector<4> x(1.0, 0.5, 0.3, -0.4);
    ocp.path_rows(2, x, rows);
    ASSERT_EQ(rows.count, 2);
    EXPECT_DOUBLE_EQ(rows.g[0], (Vector2(1.0, 0.5) - Vector2(1.5, 0.05)).squaredNorm());
    EXPECT_DOUBLE_EQ(rows.g[1], 0.25);
    EXPECT_EQ(rows.slack[0], soft ? 0 : -1);  // the keep-out term's slack comes first
    EXPECT_EQ(rows.slack[1], 1);              // then the speed limit's
    EXPECT_EQ(ocp.slack_in_use(0), soft ? 1 : 0);
    EXPECT_EQ(ocp.slack_in_use(1), 1);
    EXPECT_EQ(ocp.slack_penalty(1).l1, 5e2);
    EXPECT_EQ(rows.J(1, 2), 0.6);
    // The costs skip the constraint terms: the sum of the two tracking terms alone.
    const double expected = std::pow(1.0 - 3.0, 2) + 0.25 + 0.1 * 0.09 + 0.1 * 0.16 + 0.1 * (0.25 + 0.04);
    EXPECT_NEAR(ocp.node_cost(2, x, Vector<2>(0.5, 0.2)), expected, 1e-12);
  }
}

TEST(Ocp, RowCurvatureOfATermWithoutAClosedFormIsDifferenced) {
  // d^2 |p - c|^2 = 2 I on the position block, d^2 |v|^2 = 2 I on the velocity block.
  const PlanarOcp ocp = planar_problem(false);
  PlanarOcp::RowMultipliers y{};
  y[0] = 0.7;
  y[1] = -0.3;
  PlanarOcp::Hessian H = PlanarOcp::Hessian::Zero();
  auto ws = ocp.curvature_workspace();
  ocp.add_curvature(3, Vector<4>(1.0, 0.5, 0.3, -0.4), Vector<2>::Zero(), 0.0, Vector<4>::Zero(), y, ws, H);
  PlanarOcp::Hessian expected = PlanarOcp::Hessian::Zero();
  expected.diagonal().head<4>() << 1.4, 1.4, -0.6, -0.6;
  EXPECT_LT((H - expected).cwiseAbs().maxCoeff(), 1e-6) << H;
}

TEST(Ocp, SqpOnAUserProblemConvergesAndMatchesIpopt) {
  for (bool soft : {false, true}) {
    const PlanarOcp ocp = planar_problem(soft);
    const Vector<4> x0 = Vector<4>::Zero();
    RtiSettings rs;
    rs.tolerance = 1e-8;
    rs.max_iterations = 300;
    SqpSolver<PlanarOcp> sqp(ocp, rs);
    const auto& s = sqp.solve(x0);
    ASSERT_EQ(s.status, SolverStatus::solved) << to_string(s.status) << " soft " << soft;
    EXPECT_LT(s.constraint_violation, 1e-7);
    // The keep-out row is active somewhere: the straight line passes 0.05 m from the centre.
    double closest = kInf;
    for (const auto& x : sqp.states()) closest = std::min(closest, (x.head<2>() - Vector2(1.5, 0.05)).norm());
    EXPECT_NEAR(closest, 0.6, 1e-4);
#if SIGHTLINE_HAS_IPOPT
    IpoptSettings is;
    is.tolerance = 1e-10;
    IpoptSolver ipopt(is);
    OcpNlp<PlanarOcp> nlp(ocp, x0, sqp.states(), sqp.inputs());
    const IpoptResult r = ipopt.solve(nlp);
    ASSERT_TRUE(r.converged());
    EXPECT_NEAR(r.objective, s.objective, 1e-6 * (1.0 + std::abs(s.objective)));
#endif
  }
}

/// A term that declares one row and appends three: a user's bug that used to write past the
/// node's arrays.
using OverfullTerm = sightline_test::OverfullRows<4, 3>;

TEST(Ocp, ATermBeyondItsRowsPoisonsItsNodeInsteadOfWritingPastIt) {
  using OverfullOcp = Ocp<PlanarIntegrator, Goal, OverfullTerm>;
  static_assert(OverfullOcp::max_rows == 1);
  OcpSettings<PlanarIntegrator> os;
  os.horizon = 5;
  os.dt = 0.2;
  os.u_lb = Vector<2>::Constant(-2.0);
  os.u_ub = Vector<2>::Constant(2.0);
  const OverfullOcp ocp(PlanarIntegrator{},
                        {Goal("goal", Vector<4>::Ones().asDiagonal(), Vector<4>::Ones().asDiagonal()), OverfullTerm{}},
                        os);
  OverfullOcp::Rows rows;
  ocp.path_rows(1, Vector<4>(1.0, 0.0, 0.0, 0.0), rows);
  EXPECT_EQ(rows.count, 1);
  EXPECT_TRUE(rows.overflowed);
  EXPECT_TRUE(std::isnan(rows.g[0]));
  ocp.path_rows(1, Vector<4>(1.0, 0.0, 0.0, 0.0), rows);  // evaluated afresh: flagged again, not twice
  EXPECT_EQ(rows.count, 1);
  // The solver answers with a finite command from its failure policy.
  RtiSolver<OverfullOcp> rti(ocp);
  const auto& s = rti.feedback(Vector<4>(1.0, 0.0, 0.0, 0.0));
  EXPECT_NE(s.status, SolverStatus::solved);
  EXPECT_NE(s.source, CommandSource::optimal);
  EXPECT_TRUE(s.command.allFinite());
}

TEST(Ocp, PaperRowsComeInTermOrderWithTheirSlacks) {
  PaperProblemSettings ps;
  ps.field_of_view.mode = ConstraintMode::soft;
  PaperOcp ocp = make_paper_ocp(ps);
  for (int i = 0; i < 3; ++i) {
    Obstacle o;
    o.position = Vector3(2.0 + i, 0.5 * i, 1.0);
    ocp.add_obstacle(o);
  }
  PaperOcp::Rows rows;
  ocp.path_rows(4, hover_state(Vector3(0.0, 0.0, 1.0)), rows);
  ASSERT_EQ(rows.count, 5);
  for (int r = 0; r < 3; ++r) EXPECT_EQ(rows.slack[static_cast<std::size_t>(r)], r);
  EXPECT_EQ(rows.slack[3], kMaxObstacles);  // the image rows' slacks follow the obstacle slots
  EXPECT_EQ(rows.slack[4], kMaxObstacles + 1);
  for (int s = 0; s < PaperOcp::max_slacks; ++s) EXPECT_EQ(ocp.slack_in_use(s), s < 3 || s >= kMaxObstacles) << s;
  ocp.term<ObstacleDistance>().set_mode(ConstraintMode::hard, SlackPenalty{});
  ocp.path_rows(4, hover_state(Vector3(0.0, 0.0, 1.0)), rows);
  EXPECT_EQ(rows.slack[0], -1);
  EXPECT_EQ(ocp.slack_in_use(0), 0);
}

}  // namespace
}  // namespace sightline
