// Tests for sightline::StagewiseQp (solvers/stagewise_qp.hpp) and the stage-wise path of the
// solvers: on seeded random stage-wise QPs the same solution, multipliers and active set as
// DenseQp on the condensed QP (and as Ipopt), the Riccati sweep against the condensed Hessian,
// infeasible, degenerate, non-convex and invalid problems, the warm start, no allocation; and
// RtiSolver / SqpSolver on the paper's problem giving the same steps on both paths.
#include "support/allocation_counter.hpp"  // first: before anything includes Eigen

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <fmt/core.h>

#include "sightline/solvers/condensing.hpp"
#include "sightline/solvers/dense_qp.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"
#include "sightline/solvers/stagewise_qp.hpp"
#include "support/paper_instance.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#include "sightline/solvers/nlp_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#endif

namespace sightline {
inline void PrintTo(QpStatus s, std::ostream* os) { *os << to_string(s); }
inline void PrintTo(SolverStatus s, std::ostream* os) { *os << to_string(s); }
}  // namespace sightline

namespace {

using namespace sightline;

constexpr int NX = 9, NU = 4, NS = 3, NR = 4;
using Cond = Condenser<NX, NU, NS, NR, 2>;
using Qp = StagewiseQp<Cond>;

/// A random stage-wise QP, loaded into two condensers: one forming the dense QP (H, C, g0, F,
/// cl0, E), one in the stage-wise mode (nothing condensed). Rows: three per node on the
/// position block (one soft two-sided, one soft one-sided, one hard), plus input-rate rows;
/// input boxes around the current inputs; dx0 random.
struct RandomQp {
  int N;
  Cond dense, stage;
  std::vector<Vector<NU>> u;
  Eigen::VectorXd lb, ub;
  Vector<NX> dx0;

  RandomQp(int horizon, unsigned seed, double box = 0.6, double row_width = 1.0)
      : N(horizon), dense(horizon), stage(horizon), u(static_cast<std::size_t>(horizon)) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> nd(0.0, 1.0);
    auto mat = [&](auto& X, double scale) {
      for (int j = 0; j < X.cols(); ++j)
        for (int i = 0; i < X.rows(); ++i) X(i, j) = scale * nd(rng);
    };
    dense.form_hessian = true;
    dense.form_factor = false;
    stage.form_hessian = false;
    stage.form_factor = false;
    stage.form_rows = false;
    stage.form_stagewise = true;
    stage.form_initial_state_part = false;
    stage.fit_storage();
    for (int k = 0; k < N; ++k) {
      Matrix<NX, NX> A;
      Matrix<NX, NU> B;
      mat(A, 0.15);
      A.diagonal().array() += 1.0;
      // the double-integrator form in the first six columns half of the time (both branches)
      if (k % 2 == 0) {
        A.leftCols(6).setZero();
        for (int i = 0; i < 6; ++i) A(i, i) = 1.0;
        for (int i = 0; i < 3; ++i) A(i, i + 3) = 0.2;
      }
      mat(B, 0.5);
      Vector<NX> dk;
      mat(dk, 0.1);
      for (Cond* c : {&dense, &stage}) {
        c->A[k] = A;
        c->B[k] = B;
        c->d[k] = dk;
      }
    }
    for (int k = 0; k <= N; ++k) {
      NodeQuadratic<NX, NU> q;
      Matrix<NX + NU, NX + NU> J;
      mat(J, 0.7);
      const Matrix<NX + NU, NX + NU> W = J.transpose() * J + 0.3 * Matrix<NX + NU, NX + NU>::Identity();
      q.Q = W.topLeftCorner<NX, NX>();
      q.S = W.bottomLeftCorner<NU, NX>();
      q.R = W.bottomRightCorner<NU, NU>();
      mat(q.q, 2.0);
      mat(q.r, 2.0);
      PathRows<NX, NR> rows;
      if (k > 0) {
        rows.count = 3;
        for (int r = 0; r < rows.count; ++r) {
          rows.J.row(r).setZero();
          for (int i = 0; i < 3; ++i) rows.J(r, i) = nd(rng);
          rows.g[r] = 0.5 * nd(rng);
          rows.lower[r] = r == 1 ? -kInf : -row_width;
          rows.upper[r] = r == 0 ? row_width : (r == 1 ? 0.5 * row_width : kInf);
          rows.slack[r] = r < 2 ? r : -1;
        }
      }
      for (Cond* c : {&dense, &stage}) {
        c->quad[k] = q;
        c->rows[k] = rows;
      }
    }
    for (int k = 0; k < N; ++k) mat(u[k], 0.3);
    for (Cond* c : {&dense, &stage}) {
      c->slack_used << true, true, false;
      c->slack_l1 << 5.0, 2.0, 1.0;
      c->slack_l2 << 1.0, 0.5, 1.0;
      c->du_max.setConstant(0.8);
      c->levenberg_marquardt = 1e-8;
    }
    lb.resize(NU * N);
    ub.resize(NU * N);
    for (int i = 0; i < NU * N; ++i) {
      lb[i] = -box * (1.0 + 0.3 * std::abs(nd(rng)));
      ub[i] = box * (1.0 + 0.3 * std::abs(nd(rng)));
    }
    mat(dx0, 0.5);
  }

  /// DenseQp on the condensed QP.
  QpStatus solve_dense(DenseQp& qp) {
    dense.condense(u);
    const int na = dense.num_active_variables(), mu = dense.rows_used();
    EXPECT_EQ(qp.set_dimensions(na, mu), QpStatus::solved);
    const DenseQp::ConstraintsTransposed C{dense.C.topLeftCorner(mu, na).transpose()};
    const QpStatus ms = qp.set_matrices(dense.H.topLeftCorner(na, na), C, HessianTriangle::lower);
    if (ms != QpStatus::solved) return ms;
    Eigen::VectorXd g, cl, cu;
    g.setZero(dense.num_variables());
    cl.setZero(dense.num_rows());
    cu.setZero(dense.num_rows());
    dense.feedback_vectors(dx0, g, cl, cu);
    Eigen::VectorXd l(na), h(na);
    l.head(NU * N) = lb;
    h.head(NU * N) = ub;
    l.tail(na - NU * N).setZero();
    h.tail(na - NU * N).setConstant(kInf);
    return qp.solve(g.head(na), l, h, cl.head(mu), cu.head(mu));
  }

  /// StagewiseQp on the same data.
  QpStatus solve_stagewise(Qp& qp) {
    stage.condense(u);
    const QpStatus ps = qp.prepare(stage);
    if (ps != QpStatus::solved) return ps;
    return qp.solve(stage, dx0, lb, ub);
  }
};

DenseQpSettings qp_settings() {
  DenseQpSettings s;
  s.report_residuals = true;
  return s;
}

/// The two results agree: z, multipliers, and the active set where it is unique (every active
/// constraint's multiplier clearly non-zero: strict complementarity).
void expect_same_solution(const DenseQpResults& a, const DenseQpResults& b, int n, int m, int ncap,
                          const std::string& what, double tol = 1e-8) {
  const double zs = std::max(1.0, b.z.head(n).cwiseAbs().maxCoeff());
  EXPECT_LE((a.z.head(n) - b.z.head(n)).cwiseAbs().maxCoeff(), tol * zs) << what << ": z";
  const double ys = std::max(1.0, std::max(b.y_bound.head(n).cwiseAbs().maxCoeff(),
                                           m > 0 ? b.y_row.head(m).cwiseAbs().maxCoeff() : 0.0));
  EXPECT_LE((a.y_bound.head(n) - b.y_bound.head(n)).cwiseAbs().maxCoeff(), 1e3 * tol * ys) << what << ": y_bound";
  if (m > 0) {
    EXPECT_LE((a.y_row.head(m) - b.y_row.head(m)).cwiseAbs().maxCoeff(), 1e3 * tol * ys) << what << ": y_row";
  }
  bool unique = true;
  for (int j = 0; j < n; ++j)
    if (b.active_set[j] != 0 && std::abs(b.y_bound[j]) < 1e-6 * ys) unique = false;
  for (int i = 0; i < m; ++i)
    if (b.active_set[ncap + i] != 0 && std::abs(b.y_row[i]) < 1e-6 * ys) unique = false;
  if (!unique) return;
  for (int j = 0; j < n; ++j) EXPECT_EQ(a.active_set[j], b.active_set[j]) << what << ": bound " << j;
  for (int i = 0; i < m; ++i) EXPECT_EQ(a.active_set[ncap + i], b.active_set[ncap + i]) << what << ": row " << i;
}

TEST(StagewiseQp, MatchesDenseQpOnRandomStagewiseQps) {
  int active_rows = 0, active_bounds = 0, changes = 0;
  for (int N : {1, 2, 5, 10, 20}) {
    for (unsigned seed = 0; seed < 8; ++seed) {
      RandomQp p(N, 100 * N + seed);
      DenseQp dqp(p.dense.num_variables(), p.dense.num_rows(), qp_settings());
      Qp sqp(p.stage, DenseQpSettings{});
      const QpStatus a = p.solve_stagewise(sqp);
      const QpStatus b = p.solve_dense(dqp);
      const std::string what = fmt::format("N={} seed={}", N, seed);
      ASSERT_EQ(b, QpStatus::solved) << what;
      ASSERT_EQ(a, QpStatus::solved) << what;
      ASSERT_EQ(sqp.num_variables(), dqp.num_variables());
      ASSERT_EQ(sqp.num_rows(), dqp.num_rows());
      expect_same_solution(sqp.results(), dqp.results(), dqp.num_variables(), dqp.num_rows(),
                           p.dense.num_variables(), what);
      const auto& r = dqp.results();
      for (int j = 0; j < dqp.num_variables(); ++j) active_bounds += r.active_set[j] != 0;
      for (int i = 0; i < dqp.num_rows(); ++i) active_rows += r.active_set[p.dense.num_variables() + i] != 0;
      changes += sqp.results().active_set_changes;
      // The state steps are the dynamics' response to the solution.
      std::vector<Vector<NX>> dx(static_cast<std::size_t>(N + 1));
      std::vector<Vector<NU>> du(static_cast<std::size_t>(N));
      p.stage.expand(p.dx0, sqp.results().z, dx);
      for (int k = 0; k <= N; ++k)
        EXPECT_LE((dx[k] - sqp.state_steps()[k]).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + dx[k].norm())) << what;
    }
  }
  // The comparison covers active bounds, rows (and slacks at zero) and active-set changes.
  EXPECT_GT(active_bounds, 50);
  EXPECT_GT(active_rows, 50);
  EXPECT_GT(changes, 100);
}

TEST(StagewiseQp, SweepSolvesWithTheCondensedHessian) {
  // No inequality: the solution is -H^-1 g of the condensed QP, with H and g formed densely.
  for (int N : {1, 3, 12}) {
    RandomQp p(N, 7 + N, 1e30, 1e30);
    for (int k = 1; k <= N; ++k) p.dense.rows[k].count = p.stage.rows[k].count = 0;
    p.dense.du_max.setConstant(kInf);
    p.stage.du_max.setConstant(kInf);
    p.dense.condense(p.u);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(p.dense.num_variables()), cl, cu;
    cl.setZero(p.dense.num_rows());
    cu.setZero(p.dense.num_rows());
    p.dense.feedback_vectors(p.dx0, g, cl, cu);
    const int nU = NU * N;
    const Eigen::VectorXd z = -p.dense.H.topLeftCorner(nU, nU).llt().solve(g.head(nU));
    Qp qp(p.stage, DenseQpSettings{});
    ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);
    EXPECT_LE((qp.results().z.head(nU) - z).cwiseAbs().maxCoeff(), 1e-10 * (1.0 + z.cwiseAbs().maxCoeff())) << N;
    EXPECT_EQ(qp.working_set_size(), 2) << "the two slacks in use at zero";
    EXPECT_EQ(qp.sweeps(), 2) << "the unconstrained point and the set's: the slack bounds need no sweep";
  }
}

TEST(StagewiseQp, WarmStartFromTheLastActiveSetSolvesWithoutDualSteps) {
  RandomQp p(10, 5);
  Qp qp(p.stage, DenseQpSettings{});
  ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);
  const DenseQpResults first = qp.results();
  ASSERT_GT(first.iterations, 0);
  ASSERT_GT(qp.working_set_size(), 3);
  ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);
  EXPECT_EQ(qp.results().iterations, 0);
  EXPECT_EQ(qp.results().active_set_changes, 0);
  EXPECT_EQ(qp.results().active_set, first.active_set);
  EXPECT_LE((qp.results().z - first.z).cwiseAbs().maxCoeff(), 1e-12);
  // Cold, and after reset(): the same solution with dual steps again.
  qp.set_warm_start(WarmStart::cold);
  ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);
  EXPECT_EQ(qp.results().iterations, first.iterations);
  qp.set_warm_start(WarmStart::previous);
  qp.reset();
  ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);
  EXPECT_EQ(qp.results().iterations, first.iterations);
  EXPECT_LE((qp.results().z - first.z).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(StagewiseQp, InfeasibleProblemsReportIt) {
  // Crossed input bounds.
  {
    RandomQp p(4, 1);
    p.lb[5] = 1.0;
    p.ub[5] = 0.5;
    Qp qp(p.stage, DenseQpSettings{});
    EXPECT_EQ(p.solve_stagewise(qp), QpStatus::primal_infeasible);
  }
  // Two hard rows on the same position that cannot both hold: J dx >= 1 and J dx <= -1.
  for (int N : {3, 8}) {
    RandomQp p(N, 2);
    for (Cond* c : {&p.dense, &p.stage}) {
      auto& R = c->rows[2];
      R.count = 4;
      R.J.row(3) = R.J.row(2);
      R.g[2] = R.g[3] = 0.0;
      R.slack[2] = R.slack[3] = -1;
      R.lower[2] = 1.0;
      R.upper[2] = kInf;
      R.lower[3] = -kInf;
      R.upper[3] = -1.0;
    }
    Qp qp(p.stage, DenseQpSettings{});
    DenseQp dqp(p.dense.num_variables(), p.dense.num_rows(), qp_settings());
    EXPECT_EQ(p.solve_dense(dqp), QpStatus::primal_infeasible) << N;
    EXPECT_EQ(p.solve_stagewise(qp), QpStatus::primal_infeasible) << N;
  }
}

TEST(StagewiseQp, DependentActiveRowsAreSolved) {
  // The same hard row twice, and a third row a multiple of it: at most one can be in an
  // independent working set; the solution is the dense QP's, and the multipliers together act
  // the same.
  for (int N : {3, 10}) {
    RandomQp p(N, 3, 0.6, 0.05);
    for (Cond* c : {&p.dense, &p.stage}) {
      auto& R = c->rows[N];
      R.count = 4;
      R.slack[2] = -1;
      R.J.row(3) = -2.0 * R.J.row(2);
      R.g[3] = -2.0 * R.g[2];
      R.lower[3] = -2.0 * R.upper[2];
      R.upper[3] = -2.0 * R.lower[2];
    }
    Qp qp(p.stage, DenseQpSettings{});
    DenseQp dqp(p.dense.num_variables(), p.dense.num_rows(), qp_settings());
    ASSERT_EQ(p.solve_dense(dqp), QpStatus::solved) << N;
    ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved) << N;
    const int n = dqp.num_variables();
    const auto& a = qp.results();
    const auto& b = dqp.results();
    EXPECT_LE((a.z.head(n) - b.z.head(n)).cwiseAbs().maxCoeff(), 1e-8 * (1.0 + b.z.cwiseAbs().maxCoeff())) << N;
    // The primal point is feasible: the rows at node N hold within the tolerance.
    std::vector<Vector<NX>> dx(static_cast<std::size_t>(N + 1));
    p.stage.expand(p.dx0, a.z, dx);
    const auto& R = p.stage.rows[N];
    for (int r : {2, 3}) {
      const double v = R.g[r] + R.J.row(r).dot(dx[N]);
      EXPECT_GE(v, R.lower[r] - 1e-8) << N << " row " << r;
      EXPECT_LE(v, R.upper[r] + 1e-8) << N << " row " << r;
    }
  }
}

TEST(StagewiseQp, NonConvexAndInvalidDataAreRefused) {
  RandomQp p(5, 4);
  Qp qp(p.stage, DenseQpSettings{});
  p.stage.quad[2].R = -p.stage.quad[2].R;
  p.stage.quad[2].R.diagonal().array() -= 1000.0;
  EXPECT_EQ(p.solve_stagewise(qp), QpStatus::not_convex);
  EXPECT_EQ(qp.solve(p.stage, p.dx0, p.lb, p.ub), QpStatus::not_convex);  // every solve until a good prepare
  EXPECT_EQ(qp.results().status, QpStatus::not_convex);
  RandomQp q(5, 4);
  q.stage.B[1](3, 2) = std::nan("");
  EXPECT_EQ(q.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp r(5, 4);
  r.dx0[3] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(r.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp s(5, 4);
  s.lb[0] = std::nan("");
  EXPECT_EQ(s.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp t(5, 4);
  t.stage.quad[3].q[1] = std::nan("");
  EXPECT_EQ(t.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp rg(5, 4);
  rg.stage.rows[3].g[0] = std::nan("");  // a row's value
  EXPECT_EQ(rg.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp rj(5, 4);
  rj.stage.rows[2].J(1, 0) = std::nan("");  // a row's Jacobian
  EXPECT_EQ(rj.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp rq(5, 4);
  rq.stage.quad[4].Q(0, 0) = std::nan("");
  EXPECT_EQ(rq.solve_stagewise(qp), QpStatus::invalid_input);
  RandomQp w(5, 4);
  w.stage.slack_l2[0] = 0.0;  // a slack in use without curvature: not strictly convex
  EXPECT_EQ(w.solve_stagewise(qp), QpStatus::not_convex);
  // A QP solved before is solvable again after all this (nothing is left in a bad state).
  RandomQp good(5, 4);
  EXPECT_EQ(good.solve_stagewise(qp), QpStatus::solved);
  // A solve on another condenser than the one prepared (a copied solver's) prepares it first.
  RandomQp other(5, 14);
  other.stage.condense(other.u);
  ASSERT_EQ(qp.solve(other.stage, other.dx0, other.lb, other.ub), QpStatus::solved);
  Qp fresh(other.stage, DenseQpSettings{});
  ASSERT_EQ(other.solve_stagewise(fresh), QpStatus::solved);
  EXPECT_LE((qp.results().z - fresh.results().z).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(StagewiseQp, PrepareAndSolveDoNotAllocate) {
  RandomQp p(20, 9);
  Qp qp(p.stage, DenseQpSettings{});
  ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);  // sized on first use: the condenser's storage
  qp.set_warm_start(WarmStart::cold);
  sightline_test::AllocationCounter counter;
  const QpStatus st = p.solve_stagewise(qp);
  counter.stop();
  EXPECT_EQ(st, QpStatus::solved);
  EXPECT_GT(qp.results().iterations, 5);
  EXPECT_EQ(counter.all(), 0);
}

#if SIGHTLINE_HAS_IPOPT
/// The condensed QP as an NLP for Ipopt: dense H and C.
class DenseQpNlp : public NlpProblem {
 public:
  DenseQpNlp(Eigen::MatrixXd H, Eigen::VectorXd g, Eigen::MatrixXd C, Eigen::VectorXd lb, Eigen::VectorXd ub,
             Eigen::VectorXd cl, Eigen::VectorXd cu)
      : H_(std::move(H)), g_(std::move(g)), C_(std::move(C)), lb_(std::move(lb)), ub_(std::move(ub)),
        cl_(std::move(cl)), cu_(std::move(cu)) {}
  int num_variables() const override { return static_cast<int>(g_.size()); }
  int num_constraints() const override { return static_cast<int>(C_.rows()); }
  void bounds(VecRef w_lb, VecRef w_ub, VecRef g_lb, VecRef g_ub) const override {
    w_lb = lb_;
    w_ub = ub_;
    g_lb = cl_;
    g_ub = cu_;
  }
  void initial_guess(VecRef w0) const override { w0 = (lb_.cwiseMax(-1.0) + ub_.cwiseMin(1.0)) / 2.0; }
  double objective(const CVecRef& w) override { return 0.5 * w.dot(H_ * w) + g_.dot(w); }
  void gradient(const CVecRef& w, VecRef grad) override { grad = H_ * w + g_; }
  void constraints(const CVecRef& w, VecRef c) override { c = C_ * w; }
  int jacobian_nonzeros() const override { return static_cast<int>(C_.size()); }
  void jacobian_structure(IVecRef rows, IVecRef cols) const override {
    int i = 0;
    for (int r = 0; r < C_.rows(); ++r)
      for (int c = 0; c < C_.cols(); ++c, ++i) {
        rows[i] = r;
        cols[i] = c;
      }
  }
  void jacobian_values(const CVecRef&, VecRef values) override {
    int i = 0;
    for (int r = 0; r < C_.rows(); ++r)
      for (int c = 0; c < C_.cols(); ++c) values[i++] = C_(r, c);
  }
  int hessian_nonzeros() const override { return static_cast<int>(H_.rows() * (H_.rows() + 1) / 2); }
  void hessian_structure(IVecRef rows, IVecRef cols) const override {
    int i = 0;
    for (int r = 0; r < H_.rows(); ++r)
      for (int c = 0; c <= r; ++c, ++i) {
        rows[i] = r;
        cols[i] = c;
      }
  }
  void hessian_values(const CVecRef&, double sigma, const CVecRef&, VecRef values) override {
    int i = 0;
    for (int r = 0; r < H_.rows(); ++r)
      for (int c = 0; c <= r; ++c) values[i++] = sigma * H_(r, c);
  }

 private:
  Eigen::MatrixXd H_;
  Eigen::VectorXd g_;
  Eigen::MatrixXd C_;
  Eigen::VectorXd lb_, ub_, cl_, cu_;
};

TEST(StagewiseQp, MatchesIpoptOnRandomStagewiseQps) {
  for (int N : {2, 6, 15}) {
    for (unsigned seed = 0; seed < 3; ++seed) {
      RandomQp p(N, 50 + 10 * N + seed);
      Qp qp(p.stage, DenseQpSettings{});
      ASSERT_EQ(p.solve_stagewise(qp), QpStatus::solved);
      p.dense.condense(p.u);
      const int na = p.dense.num_active_variables(), mu = p.dense.rows_used(), nU = NU * N;
      Eigen::VectorXd g = Eigen::VectorXd::Zero(p.dense.num_variables()), cl, cu;
      cl.setZero(p.dense.num_rows());
      cu.setZero(p.dense.num_rows());
      p.dense.feedback_vectors(p.dx0, g, cl, cu);
      Eigen::VectorXd l(na), h(na);
      l.head(nU) = p.lb;
      h.head(nU) = p.ub;
      l.tail(na - nU).setZero();
      h.tail(na - nU).setConstant(kInf);
      DenseQpNlp nlp(p.dense.H.topLeftCorner(na, na), g.head(na), p.dense.C.topLeftCorner(mu, na), l, h,
                     cl.head(mu), cu.head(mu));
      IpoptSettings is;
      is.tolerance = 1e-10;
      IpoptSolver ipopt(is);
      const IpoptResult r = ipopt.solve(nlp);
      ASSERT_TRUE(r.converged()) << r.message;
      const Eigen::VectorXd z = qp.results().z.head(na);
      EXPECT_LE((z - r.w).cwiseAbs().maxCoeff(), 1e-6 * (1.0 + r.w.cwiseAbs().maxCoeff()))
          << fmt::format("N={} seed={}", N, seed);
      EXPECT_NEAR(nlp.objective(z), r.objective, 1e-8 * (1.0 + std::abs(r.objective)));
    }
  }
}
#endif

// ------------------------------------------------------------------ the solvers on both paths
using M = QuadrotorModel;
using Rti = RtiSolver<PaperOcp>;
using Sqp = SqpSolver<PaperOcp>;

RtiSettings with_method(QpMethod m) {
  RtiSettings rs;
  rs.qp_method = m;
  return rs;
}

TEST(StagewiseQp, SettingsChooseThePathByTheHorizon) {
  const RtiSettings rs;
  EXPECT_EQ(rs.qp_method, QpMethod::automatic);
  EXPECT_TRUE(rs.stagewise_qp(1));  // the real-time iteration: stage-wise at every horizon
  EXPECT_TRUE(rs.stagewise_qp(kSqpStagewiseFromHorizon, true));
  EXPECT_FALSE(rs.stagewise_qp(kSqpStagewiseFromHorizon - 1, true));
  EXPECT_TRUE(with_method(QpMethod::stagewise).stagewise_qp(1));
  EXPECT_FALSE(with_method(QpMethod::condensed).stagewise_qp(1000));
  EXPECT_EQ(to_string(QpMethod::stagewise), "stagewise");
  RtiSettings bad;
  bad.qp_method = static_cast<QpMethod>(9);
  try {
    bad.validate();
    ADD_FAILURE() << "an unknown qp_method was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("RtiSettings.qp_method"), std::string::npos) << e.what();
  }
  PaperProblemSettings ps;
  ps.ocp.horizon = 10;
  const Rti a(make_paper_ocp(ps), with_method(QpMethod::stagewise));
  EXPECT_TRUE(a.stagewise_qp());
  const Rti b(make_paper_ocp(ps), with_method(QpMethod::condensed));
  EXPECT_FALSE(b.stagewise_qp());
  const Rti c(make_paper_ocp(ps));
  EXPECT_TRUE(c.stagewise_qp());
  const Sqp d(make_paper_ocp(ps));
  EXPECT_FALSE(d.stagewise_qp());
  ps.ocp.horizon = kSqpStagewiseFromHorizon;
  const Sqp e(make_paper_ocp(ps));
  EXPECT_TRUE(e.stagewise_qp());
}

// Closed loop past obstacles, with rate rows and a soft field of view: both paths give the same
// commands on the first solver's states, and the same full solves.
TEST(StagewiseQp, RtiAndSqpGiveTheSameStepsOnBothPaths) {
  PaperProblemSettings ps;
  ps.ocp.du_max = M::Input(5.0, 0.3, 0.3, 0.5);
  ps.field_of_view.mode = ConstraintMode::soft;
  for (int N : {10, 25}) {
    ps.ocp.horizon = N;
    for (unsigned seed : {3u, 11u}) {
      const auto in = sightline_test::paper_instance(seed, 3, ps);
      Rti cond(in.ocp, with_method(QpMethod::condensed)), stage(in.ocp, with_method(QpMethod::stagewise));
      ASSERT_TRUE(stage.stagewise_qp());
      M::State x = in.x0;
      const Rk4<M> plant;
      int qp_iterations = 0, active = 0;
      for (int i = 0; i < 250; ++i) {
        const auto& a = stage.feedback(x);
        const auto& b = cond.feedback(x);
        ASSERT_EQ(a.status, b.status) << seed << " step " << i;
        EXPECT_LE((a.command - b.command).cwiseAbs().maxCoeff(), 1e-7) << N << " " << seed << " step " << i;
        EXPECT_NEAR(a.stationarity, b.stationarity, 1e-7 * (1.0 + b.stationarity)) << seed << " step " << i;
        qp_iterations += a.qp_iterations;
        active += stage.stagewise().working_set_size();
        stage.prepare();
        cond.prepare();
        plant.integrate(M(), x, a.command, 0.01, x);
      }
      EXPECT_GT(qp_iterations, 0) << seed << ": no active-set change: the comparison is weak";
      EXPECT_GT(active, 250 * 3) << seed << ": few active constraints";
      RtiSettings tight = with_method(QpMethod::condensed);
      tight.tolerance = 1e-8;
      Sqp full_cond(in.ocp, tight);
      tight.qp_method = QpMethod::stagewise;
      Sqp full_stage(in.ocp, tight);
      const auto& a = full_stage.solve(in.x0);
      const auto& b = full_cond.solve(in.x0);
      ASSERT_EQ(a.status, SolverStatus::solved) << seed;
      ASSERT_EQ(b.status, SolverStatus::solved) << seed;
      EXPECT_NEAR(a.sqp_iterations, b.sqp_iterations, 1) << seed;
      EXPECT_NEAR(a.objective, b.objective, 1e-9 * std::abs(b.objective)) << seed;
    }
  }
}

// An obstacle appears around the vehicle with hard rows: the QP is infeasible. The stage-wise QP
// cannot prove it (its dependence test is numerical) and ends on a working set whose normals
// are nearly dependent, which it does not certify; the condensed fallback finds the QP
// infeasible, as the condensed path does, and the failure policy answers. Without the fallback
// the step counts as failed too: never a solution that violates its own working set.
TEST(StagewiseQp, AnUncertainResultIsSolvedAgainOnTheCondensedPath) {
  PaperProblemSettings ps;
  ps.obstacles.mode = ConstraintMode::hard;
  const auto in = sightline_test::paper_instance(3, 0, ps);
  for (const bool fallback : {true, false}) {
    RtiSettings rs = with_method(QpMethod::stagewise);
    rs.stagewise_fallback = fallback;
    Rti rti(in.ocp, rs);
    for (int i = 0; i < 20; ++i) {
      ASSERT_EQ(rti.feedback(in.x0).status, SolverStatus::solved);
      EXPECT_EQ(rti.summary().condensed_fallbacks, 0);
      rti.prepare();
    }
    Obstacle o;
    o.position = in.x0.head<3>();
    rti.ocp().add_obstacle(o);
    rti.prepare();
    sightline_test::AllocationCounter counter;  // the fallback condenses into storage kept for it
    const auto s = rti.feedback(in.x0);
    counter.stop();
    EXPECT_EQ(counter.all(), 0);
    EXPECT_FALSE(rti.stagewise().certified());
    EXPECT_EQ(s.condensed_fallbacks, fallback ? 1 : 0);
    EXPECT_EQ(s.status, fallback ? SolverStatus::infeasible : SolverStatus::qp_failed) << to_string(s.status);
    EXPECT_EQ(s.source, CommandSource::previous_plan);
    EXPECT_TRUE(s.command.allFinite());
    rti.ocp().clear_obstacles();
    rti.prepare();
    const auto next = rti.feedback(in.x0);
    EXPECT_EQ(next.status, SolverStatus::solved);
    EXPECT_EQ(next.condensed_fallbacks, 0);
    EXPECT_TRUE(rti.stagewise().certified());
  }
}

TEST(StagewiseQp, SolversOnTheStagewisePathDoNotAllocate) {
  PaperProblemSettings ps;
  ps.ocp.horizon = 30;
  ps.ocp.du_max = M::Input(5.0, 0.2, 0.2, 0.5);
  ps.field_of_view.mode = ConstraintMode::soft;
  const auto in = sightline_test::paper_instance(12, 3, ps);
  Rti rti(in.ocp, with_method(QpMethod::stagewise));
  M::State x = in.x0;
  const Rk4<M> plant;
  long allocations = 0;
  for (int i = 0; i < 60; ++i) {
    std::optional<sightline_test::AllocationCounter> counter;
    if (i >= 5) counter.emplace();
    const M::Input u = rti.feedback(x).command;
    rti.prepare();
    if (counter) {
      counter->stop();
      allocations += counter->all();
    }
    plant.integrate(M(), x, u, 0.01, x);
  }
  EXPECT_EQ(allocations, 0);
  Sqp sqp(in.ocp, with_method(QpMethod::stagewise));
  sqp.solve(in.x0);  // first call: initialisation
  sqp.reset(in.x0);
  sightline_test::AllocationCounter counter;
  const auto& r = sqp.solve(in.x0);
  counter.stop();
  EXPECT_EQ(r.status, SolverStatus::solved);
  EXPECT_EQ(counter.all(), 0);
}

#if SIGHTLINE_HAS_IPOPT
TEST(StagewiseQp, SqpOnTheStagewisePathReachesIpoptsSolution) {
  // Ipopt from hover, as the SQP starts; where the two find different local minima, Ipopt
  // restarted at the SQP's point (a small first barrier parameter, so it starts there) must stay
  // at its objective: the SQP's point is a KKT point of the NLP.
  PaperProblemSettings ps;
  ps.ocp.horizon = 30;
  int same_minimum = 0;
  for (unsigned seed : {21u, 22u, 23u, 24u}) {
    const auto in = sightline_test::paper_instance(seed, 3, ps);
    RtiSettings rs = with_method(QpMethod::stagewise);
    rs.tolerance = 1e-8;
    Sqp sqp(in.ocp, rs);
    const auto& s = sqp.solve(in.x0);
    ASSERT_EQ(s.status, SolverStatus::solved) << seed;
    IpoptSettings is;
    is.tolerance = 1e-9;
    OcpNlp<PaperOcp> nlp(in.ocp, in.x0);
    nlp.set_hessian(HessianModel::exact);
    const IpoptResult r = IpoptSolver(is).solve(nlp);
    ASSERT_TRUE(r.converged()) << r.message;
    if (std::abs(s.objective - r.objective) <= 1e-6 * std::abs(r.objective)) {
      ++same_minimum;
      continue;
    }
    is.mu_init = 1e-9;
    is.bound_push = 1e-9;
    OcpNlp<PaperOcp> at_sqp(in.ocp, in.x0, sqp.states(), sqp.inputs());
    at_sqp.set_hessian(HessianModel::exact);
    const IpoptResult rr = IpoptSolver(is).solve(at_sqp);
    ASSERT_TRUE(rr.converged()) << rr.message;
    EXPECT_NEAR(s.objective, rr.objective, 1e-6 * std::abs(rr.objective)) << seed;
  }
  EXPECT_GE(same_minimum, 2);
}
#endif

}  // namespace
