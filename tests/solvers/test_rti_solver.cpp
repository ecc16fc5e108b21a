// Properties of the RTI SQP (issue: the OCP and its solvers): LQ in one iteration, agreement
// with Ipopt on the same NLP, zero-change warm start, the failure policy, no allocation.
// Several instances on several threads: test_rti_threads.cpp.
#include "support/allocation_counter.hpp"  // first: before anything includes Eigen
#include "support/overfull_rows.hpp"
#include "support/paper_instance.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "sightline/config.hpp"
#include "sightline/costs/autodiff_cost.hpp"
#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/solvers/fault_injection.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#endif

namespace sightline {
namespace {

using M = QuadrotorModel;
using Solver = RtiSolver<PaperOcp>;
using Sqp = SqpSolver<PaperOcp>;

// ------------------------------------------------------------------ a linear-quadratic problem
struct DoubleIntegrator {
  static constexpr int nx = 4, nu = 2;
  using State = Vector<4>;
  using Input = Vector<2>;
  using StateJacobian = Matrix<4, 4>;
  using InputJacobian = Matrix<4, 2>;
  void dynamics(const State& x, const Input& u, State& xd) const { xd << x[2], x[3], u[0] - 0.3 * x[2], u[1]; }
  void dynamics(const State& x, const Input& u, State& xd, StateJacobian& A, InputJacobian& B) const {
    dynamics(x, u, xd);
    A.setZero();
    A(0, 2) = A(1, 3) = 1.0;
    A(2, 2) = -0.3;
    B.setZero();
    B(2, 0) = B(3, 1) = 1.0;
  }
};

struct LqTracking {
  static constexpr int nr = 6;
  template <class T>
  void operator()(const NodeContext&, const Environment&, const Eigen::Matrix<T, 4, 1>& x,
                  const Eigen::Matrix<T, 2, 1>& u, Eigen::Matrix<T, 6, 1>& r) const {
    r[0] = 3.0 * (x[0] - 1.0);
    r[1] = 3.0 * (x[1] + 2.0);
    r[2] = x[2];
    r[3] = x[3];
    r[4] = 0.5 * u[0];
    r[5] = 0.5 * u[1];
  }
};

TEST(RtiSolver, LinearQuadraticProblemConvergesInOneIteration) {
  using Term = AutoDiffCost<LqTracking, DoubleIntegrator>;
  using LqOcp = Ocp<DoubleIntegrator, Term>;
  LqOcp ocp(DoubleIntegrator{}, std::tuple<Term>{Term("lq", {}, TermNodes::all)}, {});
  RtiSettings rs;
  rs.tolerance = 1e-8;
  rs.levenberg_marquardt = 0.0;  // exact Newton on a quadratic: the first step lands on the optimum
  SqpSolver<LqOcp> solver(ocp, rs);
  const auto& s = solver.solve(Vector<4>(0.0, 0.0, 0.5, -0.2));
  EXPECT_EQ(s.status, SolverStatus::solved) << to_string(s.status);
  EXPECT_EQ(s.sqp_iterations, 1);
  EXPECT_LT(s.stationarity, 1e-8);
  EXPECT_LT(s.defect, 1e-10);
  EXPECT_GT(s.step_norm, 0.1);  // it did move: the start was far from optimal
}

// ------------------------------------------------------------------ the paper's problem
using Instance = sightline_test::PaperInstance;

/// A hover-to-goal instance with obstacles on the straight path, so constraints are active.
Instance random_instance(unsigned seed, int obstacles, ConstraintMode mode = ConstraintMode::soft) {
  PaperProblemSettings ps;
  ps.obstacles.mode = mode;
  return sightline_test::paper_instance(seed, obstacles, ps);
}

TEST(RtiSolver, AnInitialGuessAtTheSolutionConvergesInOneStep) {
  const Instance in = random_instance(21, 2);
  RtiSettings rs;
  rs.tolerance = 1e-7;
  rs.max_iterations = 500;
  Sqp cold(in.ocp, rs);
  const auto c = cold.solve(in.x0);
  ASSERT_EQ(c.status, SolverStatus::solved);
  ASSERT_GT(c.sqp_iterations, 3);
  Sqp warm(in.ocp, rs);
  warm.set_initial_guess(cold.states(), cold.inputs());
  EXPECT_EQ(warm.states(), cold.states());
  const auto w = warm.solve(in.x0);
  EXPECT_EQ(w.status, SolverStatus::solved);
  EXPECT_EQ(w.sqp_iterations, 1);  // the first QP has no multipliers to test convergence with
  EXPECT_LT(w.step_norm, 1e-6);
  EXPECT_NEAR(w.objective, c.objective, 1e-9 * (1.0 + std::abs(c.objective)));
}

TEST(RtiSolver, ABadInitialGuessIsRejectedNamingTheEntry) {
  const Instance in = random_instance(22, 1);
  Solver sqp(in.ocp);
  sqp.reset(in.x0);
  const std::vector<M::State> before = sqp.states();
  std::vector<M::State> xs(before);
  std::vector<M::Input> us(sqp.inputs());
  const auto message = [&](const std::vector<M::State>& x, const std::vector<M::Input>& u) {
    try {
      sqp.set_initial_guess(x, u);
    } catch (const InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(std::vector<M::State>(xs.begin(), xs.end() - 1), us).find("RtiSolver.initial_guess.states"),
            std::string::npos);
  EXPECT_NE(message(xs, std::vector<M::Input>(us.begin() + 1, us.end())).find("RtiSolver.initial_guess.inputs"),
            std::string::npos);
  xs[4][M::kYaw] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(xs, us).find("RtiSolver.initial_guess.states[4][8]"), std::string::npos) << message(xs, us);
  xs[4][M::kYaw] = 0.0;
  us[2][M::kThrust] = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(xs, us).find("RtiSolver.initial_guess.inputs[2][0]"), std::string::npos) << message(xs, us);
  EXPECT_EQ(sqp.states(), before);  // nothing changed
}

TEST(RtiSolver, ConvergedSolutionMatchesIpoptOnTheSameNlp) {
#if !SIGHTLINE_HAS_IPOPT
  GTEST_SKIP() << "built without Ipopt";
#else
  int active_seen = 0, same_basin = 0;
  for (int obstacles : {0, 1, 3}) {
    for (unsigned seed = 1; seed <= 2; ++seed) {
      const Instance in = random_instance(100 * obstacles + seed, obstacles);
      RtiSettings rs;
      rs.tolerance = 1e-7;
      rs.max_iterations = 2000;
      Sqp sqp(in.ocp, rs);
      const auto s = sqp.solve(in.x0);
      ASSERT_EQ(s.status, SolverStatus::solved) << "obstacles " << obstacles << " seed " << seed;
      EXPECT_LT(s.stationarity, 1e-6);
      EXPECT_LT(s.defect, 1e-6);
      EXPECT_LT(s.constraint_violation, 1e-6);

      IpoptSettings is;
      is.tolerance = 1e-10;
      is.acceptable_tolerance = 1e-9;
      is.mu_strategy = IpoptMuStrategy::adaptive;
      IpoptSolver ipopt(is);
      // Both from the same hover start. The problem is non-convex (an obstacle can be passed on
      // either side), so where Ipopt lands in another local minimum, it is restarted from the
      // SQP's solution perturbed by ~1 cm / 0.01 rad: a true local minimum attracts it back.
      OcpNlp<PaperOcp> nlp(in.ocp, in.x0);
      IpoptResult r = ipopt.solve(nlp);
      if (!r.converged() || std::abs(r.objective - s.objective) > 1e-6 * std::abs(s.objective)) {
        std::mt19937 rng(seed);
        std::normal_distribution<double> noise(0.0, 0.01);
        std::vector<M::State> xp = sqp.states();
        std::vector<M::Input> up = sqp.inputs();
        for (auto& x : xp) x += M::State::NullaryExpr([&] { return noise(rng); });
        for (auto& u : up) u = (u + M::Input::NullaryExpr([&] { return noise(rng); }))
                                   .cwiseMax(M::input_lower_bound()).cwiseMin(M::input_upper_bound());
        OcpNlp<PaperOcp> near(in.ocp, in.x0, xp, up);
        r = ipopt.solve(near);
      } else {
        ++same_basin;
      }
      ASSERT_TRUE(r.converged()) << to_string(r.status) << " " << r.message;
      EXPECT_LT(r.dual_infeasibility, 1e-6);
      EXPECT_LT(r.constraint_violation, 1e-6);

      EXPECT_NEAR(s.objective, r.objective, 1e-6 * std::abs(r.objective)) << "obstacles " << obstacles;
      std::vector<M::State> xi;
      std::vector<M::Input> ui;
      nlp.unpack(r.w, xi, ui);
      double du = 0.0;
      for (int k = 0; k < in.ocp.horizon(); ++k) du = std::max(du, (ui[k] - sqp.inputs()[k]).cwiseAbs().maxCoeff());
      EXPECT_LT(du, 1e-4) << "obstacles " << obstacles << " seed " << seed;
      // Count instances where an input bound or a slack is active at the solution.
      bool active = s.max_slack > 1e-8;
      for (const auto& u : sqp.inputs())
        active = active || ((u - M::input_upper_bound()).maxCoeff() > -1e-7) ||
                 ((M::input_lower_bound() - u).maxCoeff() > -1e-7);
      active_seen += active;
    }
  }
  EXPECT_GE(active_seen, 3) << "the instances should exercise active constraints";
  EXPECT_GE(same_basin, 4) << "most instances: the same minimum from the same start";
#endif
}

TEST(RtiSolver, WarmStartFromItsOwnSolutionChangesNoActiveConstraint) {
  const Instance in = random_instance(7, 3);
  RtiSettings rs;
  rs.tolerance = 1e-9;
  rs.max_iterations = 1000;
  Sqp sqp(in.ocp, rs);
  ASSERT_EQ(sqp.solve(in.x0).status, SolverStatus::solved);
  EXPECT_GT(sqp.qp().working_set_size(), 0);  // something is active
  const auto again = sqp.solve(in.x0);
  EXPECT_EQ(again.status, SolverStatus::solved);
  EXPECT_EQ(again.sqp_iterations, 1);
  EXPECT_EQ(again.active_set_changes, 0);
}

// The SQP condenses without the initial state's part (x_0 is fixed there); an RTI started
// from its solution condenses with it, or a state off the plan would give a NaN QP. Two RTIs
// start from the converged SQP's trajectory (set_initial_guess), then one feeds back the
// solved state and one a perturbed state: both QPs are solved, and the perturbation moves the
// command.
TEST(RtiSolver, FeedbackFromAConvergedSqpUsesTheNewInitialState) {
  const Instance in = random_instance(11, 3);
  RtiSettings rs;
  rs.tolerance = 1e-9;
  rs.max_iterations = 1000;
  Sqp sqp(in.ocp, rs);
  ASSERT_EQ(sqp.solve(in.x0).status, SolverStatus::solved);
  Solver a(in.ocp, rs), b(in.ocp, rs);
  a.set_initial_guess(sqp.states(), sqp.inputs());
  b.set_initial_guess(sqp.states(), sqp.inputs());
  M::State off = in.x0;
  off[M::kVx] += 0.3;
  off[M::kRoll] -= 0.05;
  const auto& fa = a.feedback(in.x0);
  const auto& fb = b.feedback(off);
  ASSERT_EQ(fa.status, SolverStatus::solved) << to_string(fa.status);
  ASSERT_EQ(fb.status, SolverStatus::solved) << to_string(fb.status);
  EXPECT_EQ(fb.source, CommandSource::optimal);
  EXPECT_TRUE(fb.command.allFinite());
  EXPECT_GT((fb.command - fa.command).cwiseAbs().maxCoeff(), 1e-3);  // dx0 enters the QP
}

// ------------------------------------------------------------------ the line search's merit
// solve() takes the merit phi = f + nu |c|_1 at the current point and at the full step from the
// linearisation there, not from a second evaluation of the model. The iterates stay those of
// the direct evaluation only if the figures are bitwise the same: node models' costs and node
// costs, RK4 with and without sensitivities, path rows with and without their Jacobian. Checked
// at the iterates of solves capped at a few iteration counts, with every row family, and through
// the summary, which solve() fills from the same linearisation.
struct MeritCheck {
  bool same = true;
  std::string where;
  void expect(bool ok, const std::string& what) {
    if (!ok && same) where = what;
    same = same && ok;
  }
};

void check_linearization_is_evaluation(const Sqp& sqp, MeritCheck& c) {
  const PaperOcp& ocp = sqp.ocp();
  const auto& x = sqp.states();
  const auto& u = sqp.inputs();
  const int N = ocp.horizon();
  double defect = 0.0, violation = 0.0;
  for (int k = 0; k <= N; ++k) {
    const M::Input& uk = u[std::min(k, N - 1)];  // node N: u_{N-1}, ignored
    PaperOcp::Quadratic q;
    ocp.node_quadratic(k, x[k], uk, q);
    c.expect(q.cost == ocp.node_cost(k, x[k], uk), fmt::format("node_quadratic cost, node {}", k));
    if (k < N) {
      M::State plain, with;
      M::StateJacobian A;
      M::InputJacobian B;
      ocp.integrate(x[k], u[k], plain);
      ocp.integrate(x[k], u[k], with, A, B);
      c.expect(std::memcmp(plain.data(), with.data(), sizeof(double) * M::nx) == 0,
               fmt::format("integrate with sensitivities, node {}", k));
      defect = std::max(defect, (plain - x[k + 1]).cwiseAbs().maxCoeff());
    }
    if (k >= 1) {
      PaperOcp::Rows with, plain;
      ocp.path_rows(k, x[k], with, true);
      ocp.path_rows(k, x[k], plain, false);
      bool rows_same = with.count == plain.count;
      for (int r = 0; rows_same && r < with.count; ++r)
        rows_same = with.g[r] == plain.g[r] && with.lower[r] == plain.lower[r] && with.upper[r] == plain.upper[r] &&
                    with.slack[r] == plain.slack[r];
      c.expect(rows_same, fmt::format("path rows with Jacobian, node {}", k));
      const double v = ocp.path_violation(k, x[k], sqp.slacks());
      c.expect(v == PaperOcp::row_violation(with, sqp.slacks()), fmt::format("row_violation, node {}", k));
      violation = std::max(violation, v);
    }
  }
  // The summary at the returned trajectory, from the linearisation there.
  const auto& s = sqp.summary();
  c.expect(s.objective == sqp.objective(), fmt::format("objective {} vs {}", s.objective, sqp.objective()));
  c.expect(s.defect == defect, fmt::format("defect {} vs {}", s.defect, defect));
  c.expect(s.constraint_violation == violation, fmt::format("violation {} vs {}", s.constraint_violation, violation));
}

TEST(RtiSolver, MeritFromTheLinearizationIsTheDirectEvaluation) {
#ifdef __FMA__
  // With FMA contraction (-march=native) the two RK4 overloads round differently in the last
  // bit: the merit's defects then agree with the direct evaluation only to rounding.
  GTEST_SKIP() << "FMA contraction: the equalities hold in portable builds only (docs/solver.md)";
#endif
  struct Variant {
    std::string name;
    PaperProblemSettings ps;
    double jump = 1.0;  // paper_instance's jump_scale: 2.5 makes the line search backtrack
  };
  std::vector<Variant> variants(6);
  variants[0].name = "soft obstacles";
  variants[1].name = "hard obstacles";
  variants[1].ps.obstacles.mode = ConstraintMode::hard;
  variants[2].name = "swept rows";
  variants[2].ps.obstacles.sweep = true;
  variants[3].name = "soft field of view";
  variants[3].ps.field_of_view.mode = ConstraintMode::soft;
  variants[3].ps.field_of_view.margin = 150.0;  // tight enough to be active
  variants[4].name = "rate bounds";
  variants[4].ps.ocp.du_max = M::Input(0.8, 0.05, 0.05, 0.1);
  variants[5].name = "far goal";
  variants[5].ps.field_of_view.mode = ConstraintMode::hard;
  variants[5].ps.field_of_view.margin = 100.0;
  variants[5].jump = 2.5;
  bool backtracked = false;
  for (const Variant& v : variants) {
    const Instance in = sightline_test::paper_instance(11, 3, v.ps, v.jump);
    for (int cap : {1, 2, 3, 5, 8, 13, 21, 34, 200}) {
      RtiSettings rs;
      rs.max_iterations = cap;
      Sqp sqp(in.ocp, rs);
      long allocations = 0;
      {
        sightline_test::AllocationCounter counter;  // solve() too works in the constructor's storage
        sqp.solve(in.x0);
        counter.stop();
        allocations = counter.all();
      }
      const auto& s = sqp.summary();
      ASSERT_TRUE(s.status == SolverStatus::solved || s.status == SolverStatus::max_iterations)
          << v.name << " cap " << cap << ": " << to_string(s.status);
      EXPECT_EQ(allocations, 0) << v.name << " cap " << cap;
      MeritCheck c;
      check_linearization_is_evaluation(sqp, c);
      EXPECT_TRUE(c.same) << v.name << ", " << cap << " iterations: " << c.where;
      // A full step was rejected somewhere (so the shorter steps' path ran) when the iterates
      // differ from those of full steps.
      rs.line_search.enabled = false;
      Sqp undamped(in.ocp, rs);
      undamped.solve(in.x0);
      backtracked = backtracked || undamped.states().back() != sqp.states().back();
      if (s.status == SolverStatus::solved) break;
    }
  }
  EXPECT_TRUE(backtracked) << "no instance made the line search shorten a step";
}

// ------------------------------------------------------------------ failure policy
using Input = M::Input;

void expect_safe(const Solver& s, const M::Input& u) {
  Input lb, ub;
  s.ocp().input_bounds(0, lb, ub);
  ASSERT_TRUE(u.allFinite()) << u.transpose();
  EXPECT_TRUE((u.array() >= lb.array()).all() && (u.array() <= ub.array()).all()) << u.transpose();
}

TEST(RtiSolver, ObstacleInsideTheEllipsoidSoftModeStaysFeasible) {
  Instance in = random_instance(3, 0);
  Solver rti(in.ocp);
  for (int i = 0; i < 20; ++i) {
    rti.feedback(in.x0);
    rti.prepare();
  }
  Obstacle o;
  o.position = in.x0.head<3>() + Vector3(0.05, 0.0, 0.0);  // inside the safety ellipsoid
  rti.ocp().add_obstacle(o);
  rti.prepare();
  const auto s = rti.feedback(in.x0);
  EXPECT_EQ(s.status, SolverStatus::solved);
  EXPECT_EQ(s.source, CommandSource::optimal);
  EXPECT_GT(s.max_slack, 0.0);
  expect_safe(rti, s.command);
}

TEST(RtiSolver, ObstacleInsideTheEllipsoidHardModeFallsBackAndRecovers) {
  Instance in = random_instance(3, 0, ConstraintMode::hard);
  Solver rti(in.ocp);
  for (int i = 0; i < 20; ++i) {
    ASSERT_EQ(rti.feedback(in.x0).status, SolverStatus::solved);
    rti.prepare();
  }
  Obstacle o;
  o.position = in.x0.head<3>();
  rti.ocp().add_obstacle(o);
  rti.prepare();
  const auto s = rti.feedback(in.x0);
  EXPECT_EQ(s.status, SolverStatus::infeasible) << to_string(s.status);
  EXPECT_EQ(s.source, CommandSource::previous_plan);
  expect_safe(rti, s.command);
  // The obstacle goes away: the next step solves again from a cold QP.
  rti.ocp().clear_obstacles();
  rti.prepare();
  const auto next = rti.feedback(in.x0);
  EXPECT_EQ(next.status, SolverStatus::solved);
  EXPECT_EQ(next.source, CommandSource::optimal);
  expect_safe(rti, next.command);
}

TEST(RtiSolver, IpoptFallbackAnswersWhenTheQpFails) {
#if !SIGHTLINE_HAS_IPOPT
  GTEST_SKIP() << "built without Ipopt";
#else
  Instance in = random_instance(6, 1);
  RtiSettings rs;
  rs.ipopt_fallback = true;
  rs.ipopt_fallback_budget_s = 1.0;  // generous: this test checks the chain, not the timing
  rs.qp.max_iterations = 1;          // forces the QP to fail from a cold start
  Solver rti(in.ocp, rs);
  const auto s = rti.feedback(in.x0);
  EXPECT_EQ(s.status, SolverStatus::qp_failed) << to_string(s.status);
  EXPECT_EQ(s.source, CommandSource::fallback_solver);
  expect_safe(rti, s.command);
  // Ipopt's solution is now the trajectory: it is dynamically consistent, and it is what a
  // converged SQP finds (same NLP) up to Ipopt's tolerance.
  RtiSettings full;
  full.tolerance = 1e-7;
  Sqp sqp(in.ocp, full);
  ASSERT_EQ(sqp.solve(in.x0).status, SolverStatus::solved);
  EXPECT_LT((rti.inputs()[0] - sqp.inputs()[0]).cwiseAbs().maxCoeff(), 1e-2);
  // Without the fallback the same failure gives the last plan or hover.
  RtiSettings plain = rs;
  plain.ipopt_fallback = false;
  Solver rti2(in.ocp, plain);
  const auto s2 = rti2.feedback(in.x0);
  EXPECT_EQ(s2.source, CommandSource::hover);
  expect_safe(rti2, s2.command);
  EXPECT_THROW(Solver(in.ocp, RtiSettings{.ipopt_fallback_budget_s = 0.0}), InvalidArgument);
#endif
}

TEST(RtiSolver, PreparingTwiceAppliesProblemChangesWithoutShiftingTwice) {
  Instance in = random_instance(8, 0);
  Solver once(in.ocp), twice(in.ocp);
  for (Solver* s : {&once, &twice}) {
    for (int i = 0; i < 10; ++i) {
      s->feedback(in.x0);
      s->prepare();
    }
  }
  twice.prepare();  // nothing changed: the same linearisation, no second shift
  EXPECT_EQ(once.states(), twice.states());
  EXPECT_EQ(once.feedback(in.x0).command, twice.feedback(in.x0).command);
  once.prepare();
  twice.prepare();
  // An obstacle added after prepare() enters the QP only after the next prepare().
  Obstacle o;
  o.position = in.x0.head<3>() + Vector3(0.4, 0.0, 0.0);
  twice.ocp().add_obstacle(o);
  const Input stale = twice.feedback(in.x0).command;
  EXPECT_EQ(stale, once.feedback(in.x0).command);
  twice.prepare();
  once.prepare();
  EXPECT_NE(twice.feedback(in.x0).command, once.feedback(in.x0).command);
}

TEST(RtiSolver, NonFiniteStateIsRejectedWithoutTouchingTheSolver) {
  const Instance in = random_instance(4, 1);
  Solver a(in.ocp), b(in.ocp);
  for (int i = 0; i < 5; ++i) {
    a.feedback(in.x0), a.prepare();
    b.feedback(in.x0), b.prepare();
  }
  M::State bad = in.x0;
  bad[M::kVy] = std::numeric_limits<double>::quiet_NaN();
  const auto s = a.feedback(bad);
  EXPECT_EQ(s.status, SolverStatus::invalid_input);
  expect_safe(a, s.command);
  // a saw the NaN, b did not: the next steps agree bitwise (after re-syncing the applied input).
  b.ocp().set_last_input(a.ocp().last_input());
  const auto sa = a.feedback(in.x0);
  const auto sb = b.feedback(in.x0);
  EXPECT_EQ(sa.command, sb.command);
  EXPECT_EQ(a.states(), b.states());
}

TEST(RtiSolver, BadSetterInputThrowsNamingTheFieldAndChangesNothing) {
  Instance in = random_instance(5, 2);
  Solver rti(in.ocp);
  Obstacle bad;
  bad.size = Vector3(0.2, -0.1, 0.2);
  try {
    rti.ocp().add_obstacle(bad);
    FAIL() << "accepted a negative size";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("size"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("-0.1"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rti.ocp().environment().obstacles.size(), 2);
  EXPECT_THROW(rti.ocp().set_target(Vector3(0.0, std::nan(""), 0.0)), InvalidArgument);
  EXPECT_THROW(rti.ocp().set_input_bounds(Input::Constant(1.0), Input::Constant(0.0)), InvalidArgument);
  EXPECT_EQ(rti.ocp().settings().u_lb, M::input_lower_bound());
  EXPECT_THROW(Solver(in.ocp, RtiSettings{.tolerance = -1.0}), InvalidArgument);
}

// ------------------------------------------------------------------ closed loop, allocation
/// Flies the model itself at 100 Hz with one RTI per step; returns the commands.
std::vector<Input> fly(Solver& rti, M::State x, int steps, long* allocations = nullptr) {
  std::vector<Input> commands;
  commands.reserve(static_cast<std::size_t>(steps));
  const Rk4<M> plant;
  const M model;
  for (int i = 0; i < steps; ++i) {
    std::optional<sightline_test::AllocationCounter> counter;
    if (allocations) counter.emplace();
    const Input u = rti.feedback(x).command;
    rti.prepare();
    if (counter) {
      counter->stop();
      *allocations += counter->all();
    }
    commands.push_back(u);
    plant.integrate(model, x, u, 0.01, x);
  }
  return commands;
}

// The default Riccati factorisation of the condensed Hessian and its dense Cholesky are the same
// method to rounding: the same commands along a closed-loop flight past obstacles (on the
// first solver's states, so that rounding cannot make the flights drift apart), the same QP
// work, and the same full solves.
TEST(RtiSolver, RiccatiAndDenseFactorisationsGiveTheSameSteps) {
  EXPECT_EQ(RtiSettings{}.qp_factorization, QpFactorization::riccati);
  EXPECT_EQ(to_string(QpFactorization::dense), "dense");
  RtiSettings bad;
  bad.qp_factorization = static_cast<QpFactorization>(7);
  try {
    bad.validate();
    ADD_FAILURE() << "an unknown qp_factorization was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("RtiSettings.qp_factorization"), std::string::npos) << e.what();
  }
  for (unsigned seed : {3u, 11u}) {
    const Instance in = random_instance(seed, 3);
    RtiSettings dense_settings;
    dense_settings.qp_factorization = QpFactorization::dense;
    Solver riccati(in.ocp), dense(in.ocp, dense_settings);
    M::State x = in.x0;
    const Rk4<M> plant;
    int qp_iterations = 0;
    for (int i = 0; i < 300; ++i) {
      const auto& a = riccati.feedback(x);
      const auto& b = dense.feedback(x);
      ASSERT_EQ(a.status, b.status) << seed << " step " << i;
      EXPECT_LE((a.command - b.command).cwiseAbs().maxCoeff(), 1e-8) << seed << " step " << i;
      EXPECT_EQ(a.qp_iterations, b.qp_iterations) << seed << " step " << i;
      qp_iterations += a.qp_iterations;
      riccati.prepare();
      dense.prepare();
      plant.integrate(M(), x, a.command, 0.01, x);
    }
    EXPECT_GT(qp_iterations, 0) << seed << ": no active-set change: the comparison is weak";
    RtiSettings tight;
    tight.tolerance = 1e-8;
    Sqp full_riccati(in.ocp, tight);
    tight.qp_factorization = QpFactorization::dense;
    Sqp full_dense(in.ocp, tight);
    const auto& a = full_riccati.solve(in.x0);
    const auto& b = full_dense.solve(in.x0);
    ASSERT_EQ(a.status, SolverStatus::solved) << seed;
    ASSERT_EQ(b.status, SolverStatus::solved) << seed;
    EXPECT_NEAR(a.sqp_iterations, b.sqp_iterations, 1) << seed;
    EXPECT_NEAR(a.objective, b.objective, 1e-10 * std::abs(b.objective)) << seed;
  }
}

TEST(RtiSolver, ClosedLoopReachesTheGoalAroundObstacles) {
  Instance in = random_instance(11, 1);
  Solver rti(in.ocp);
  M::State x = in.x0;
  const Rk4<M> plant;
  double min_q = kInf;
  for (int i = 0; i < 600; ++i) {
    const auto& s = rti.feedback(x);
    ASSERT_NE(s.source, CommandSource::hover);
    rti.prepare();
    plant.integrate(M(), x, s.command, 0.01, x);
    const ObstacleSet& obs = rti.ocp().environment().obstacles;
    const Vector3 d = x.head<3>() - obs[0].position;
    min_q = std::min(min_q, d.dot(obs.weights(0).cwiseProduct(d)));
  }
  const Vector3 goal = rti.ocp().term<NavigationCost>().reference(0).head<3>();
  EXPECT_LT((x.head<3>() - goal).norm(), 0.3);
  // feedback() reports the KKT figures of its linearisation point: near hover at the goal the
  // warm-started trajectory is nearly consistent and nearly stationary.
  const auto& last = rti.feedback(x);
  EXPECT_GT(last.objective, 0.0);
  EXPECT_NEAR(last.objective, rti.objective(), 1e-9 * last.objective);
  EXPECT_LT(last.defect, 1e-3);
  EXPECT_LT(last.stationarity, 1.0);
  EXPECT_LE(last.constraint_violation, 1e-6);
  EXPECT_GT(min_q, 0.8);  // stayed (about) outside the safety ellipsoid
}

// The QP reads the condenser's U and C' where they lie (detail::DenseQpBorrow). A
// solver moved between a preparation and its feedback takes those buffers with it: it feeds
// back exactly as a twin that stayed put, with the moved-from solver destroyed (a read of its
// storage would be a use after free, which the ASan pass reports).
TEST(RtiSolver, MovedSolverFeedsBackLikeItsTwin) {
  static_assert(std::is_move_constructible_v<Solver>);
  const Instance in = random_instance(11, 3);
  Solver twin(in.ocp);
  std::optional<Solver> first(std::in_place, in.ocp);
  M::State x = in.x0;
  const Rk4<M> plant;
  const auto step = [&](Solver& a, Solver& b, int i) {
    const auto& sa = a.feedback(x);
    const auto& sb = b.feedback(x);
    EXPECT_EQ(sa.status, sb.status) << "step " << i;
    EXPECT_TRUE(sa.command == sb.command) << "step " << i;
    a.prepare();
    b.prepare();
    plant.integrate(M(), x, sa.command, 0.01, x);
  };
  for (int i = 0; i < 5; ++i) step(twin, *first, i);
  Solver moved(std::move(*first));
  first.reset();
  for (int i = 5; i < 60; ++i) step(twin, moved, i);
}

/// Declares one row and appends two: every linearisation is poisoned (PathRows::add), so every
/// QP fails on its data and the solver restarts from hover, step after step.
using OverfullRows = sightline_test::OverfullRows<4, 2>;

// The failure path that restarts from hover keeps the plan without copying it (it used to be
// swapped through a scratch trajectory; a copy would allocate in the control step).
TEST(RtiSolver, RestartFromHoverAfterBadQpDataDoesNotAllocate) {
  using Term = AutoDiffCost<LqTracking, DoubleIntegrator>;
  using BadOcp = Ocp<DoubleIntegrator, Term, OverfullRows>;
  BadOcp ocp(DoubleIntegrator{}, std::tuple<Term, OverfullRows>{Term("lq", {}, TermNodes::all), OverfullRows{}}, {});
  RtiSolver<BadOcp> rti(ocp);
  const Vector<4> x0(0.0, 0.0, 0.5, -0.2);
  for (int i = 0; i < 3; ++i) {
    (void)rti.feedback(x0);
    rti.prepare();
  }
  long allocations = 0;
  for (int i = 0; i < 20; ++i) {
    sightline_test::AllocationCounter counter;
    const auto& s = rti.feedback(x0);
    rti.prepare();
    counter.stop();
    allocations += counter.all();
    EXPECT_EQ(s.status, SolverStatus::qp_failed);
    EXPECT_EQ(s.source, CommandSource::hover);
    EXPECT_TRUE(s.command.allFinite());
  }
  EXPECT_EQ(allocations, 0);
}

TEST(RtiSolver, PrepareAndFeedbackDoNotAllocate) {
  Instance in = random_instance(12, 3);
  // The paper's rows, then the swept rows with a speed margin and the squared avoidance shape.
  for (bool levers : {false, true}) {
    PaperProblemSettings ps;
    ps.ocp.du_max = Input(5.0, 0.2, 0.2, 0.5);  // rate rows too
    ps.field_of_view.mode = ConstraintMode::soft;
    ps.obstacles.sweep = levers;
    ps.obstacles.speed_margin = levers ? 0.2 : 0.0;
    PaperOcp ocp = make_paper_ocp(ps);
    if (levers) ocp.term<AvoidanceCost>().set_shape(AvoidanceShape::inverse_squared);
    ocp.term<NavigationCost>().set_reference(in.ocp.term<NavigationCost>().reference(0));
    for (int i = 0; i < 3; ++i) ocp.add_obstacle(in.ocp.environment().obstacles[i]);
    Solver rti(ocp);
    fly(rti, in.x0, 5);  // first steps: initialisation
    long allocations = 0;
    fly(rti, in.x0, 50, &allocations);
    EXPECT_EQ(allocations, 0) << (levers ? "speed margin, squared shape" : "paper rows");
  }
  // The guard itself works: an Eigen allocation and an operator new under it are both seen.
  sightline_test::AllocationCounter counter;
  Eigen::VectorXd v(100);
  auto* w = new std::vector<int>(10);
  counter.stop();
  EXPECT_EQ(counter.eigen(), 1);
  EXPECT_GE(counter.news(), 1);
  // Both seen at malloc too, where libsightline's own Eigen code (RtiSolver<PaperOcp> is
  // compiled there, without this file's eigen_assert) allocates as well: the shared library's
  // calls to malloc bind to the test binary's definition.
  if (sightline_test::kCountsMalloc) {
    EXPECT_GE(counter.mallocs(), 2);
  }
  EXPECT_EQ(v.size() + static_cast<Eigen::Index>(w->size()), 110);
  delete w;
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
  inject_failures(solver, 2);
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

// solve() with a budget spent before its first QP returned the initial guess's u_0 as an
// optimal command (time_budget, optimal); no QP of the call was solved, so it is the plan's.
TEST(SoakRegression, SolveOutOfBudgetBeforeItsFirstQpTakesThePlan) {
  RtiSettings rs;
  rs.ipopt_fallback = false;
  rs.max_iterations = 3;
  Sqp solver(make_scenario_ocp(default_scenario()), rs);
  const M::State x = hover_state(Vector3(0.0, 0.0, 1.0));
  ASSERT_NE(solver.solve(x).source, CommandSource::hover);
  ASSERT_EQ(solver.summary().source, CommandSource::optimal);
  solver.set_time_budget_us(1e-3);
  const auto& s = solver.solve(x);
  EXPECT_EQ(s.status, SolverStatus::time_budget);
  EXPECT_EQ(s.source, CommandSource::previous_plan);
  EXPECT_TRUE(s.command.allFinite());
  solver.set_time_budget_us(0.0);
  EXPECT_EQ(solver.solve(x).source, CommandSource::optimal);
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
  inject_failures(solver, 1);
  solver.prepare();
  EXPECT_EQ(solver.feedback(x).source, CommandSource::previous_plan);
  EXPECT_EQ(solver.fallback_solves(), 0);
  inject_failures(solver, 1, 1);  // no budget, but the fallback is forced to fail
  solver.set_time_budget_us(0.0);
  solver.prepare();
  EXPECT_EQ(solver.feedback(x).source, CommandSource::previous_plan);
  EXPECT_EQ(solver.fallback_solves(), 0);
  // A budget that holds it: Ipopt runs (whether it converges within its CPU-time limit
  // depends on the machine, so only the attempt and a sane command are checked).
  solver.set_time_budget_us(1e9);
  inject_failures(solver, 1);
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
}  // namespace sightline
