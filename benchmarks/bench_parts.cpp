// The parts of one real-time iteration, each on the data of a real flight point (step
// kPointStep of the recorded quick-start flight): RK4 with sensitivities, the cost terms and
// their Gauss-Newton models, the path rows, condensing, the dense QP (set_matrices, solve, cold
// and warm), the feedback vectors and the expansion; the QP alone on both paths (QpAlone). docs/performance.md has the results.
#include "bench_common.hpp"  // first: allocation counting must see Eigen before anything else

#include <Eigen/Cholesky>

namespace {

using namespace sightline_bench;
using Cond =
    Condenser<PaperOcp::nx, PaperOcp::nu, PaperOcp::max_slacks, PaperOcp::max_rows, PaperOcp::max_two_sided_rows>;
constexpr int kPointStep = 150;  // 1.5 s into the flight: between the poles, obstacle rows live

/// The solver's data at one step of a recorded flight, just after its prepare(): the
/// linearisation point, the measured state, and the QP's active set of the step before.
struct FlightPoint {
  PaperOcp ocp;
  std::vector<M::State> x;
  std::vector<M::Input> u;
  PaperOcp::Slacks sl;
  M::State x_meas;
  Eigen::VectorXi previous_active_set;
};

FlightPoint make_point(int N, int obstacles) {
  const Flight& f = flight(N, obstacles);
  std::optional<Solver> s;
  f.prime(s);
  for (int i = 0; i < kPointStep; ++i) {
    (void)s->feedback(f.states[static_cast<std::size_t>(i)]);
    s->prepare();
  }
  return {s->ocp(), s->states(), s->inputs(), s->slacks(), f.states[kPointStep], f.active_sets[kPointStep - 1]};
}

const FlightPoint& point(int N, int obstacles) {
  static std::map<std::pair<int, int>, FlightPoint> cache;
  auto it = cache.find({N, obstacles});
  if (it == cache.end()) it = cache.emplace(std::pair{N, obstacles}, make_point(N, obstacles)).first;
  return it->second;
}

/// What RtiSolver's linearisation does: RK4 with sensitivities, node models, path rows, slacks.
void linearize(const FlightPoint& p, Cond& c) {
  const int N = p.ocp.horizon();
  for (int k = 0; k < N; ++k) {
    M::State xn;
    p.ocp.integrate(p.x[k], p.u[k], xn, c.A[k], c.B[k]);
    c.d[k] = xn - p.x[k + 1];
    p.ocp.node_quadratic(k, p.x[k], p.u[k], c.quad[k]);
    if (k > 0) p.ocp.path_rows(k, p.x[k], c.rows[k]);
  }
  p.ocp.node_quadratic(N, p.x[N], p.u[N - 1], c.quad[N]);
  p.ocp.path_rows(N, p.x[N], c.rows[N]);
  for (int s = 0; s < PaperOcp::max_slacks; ++s) {
    c.slack_used[s] = p.ocp.slack_in_use(s);
    c.slack_l1[s] = p.ocp.slack_penalty(s).l1;
    c.slack_l2[s] = p.ocp.slack_penalty(s).l2;
  }
  c.du_max = p.ocp.settings().du_max;
  c.levenberg_marquardt = rti_settings().levenberg_marquardt;
}

/// The condensed QP of the flight point, with its vectors for the measured state.
struct PointQp {
  explicit PointQp(const FlightPoint& p) : cond(p.ocp.horizon()) {
    linearize(p, cond);
    cond.form_factor = true;  // H and its Riccati factor U, for both QP preparations
    cond.fit_storage();
    cond.condense(p.u);
    const int n = cond.num_variables(), m = cond.num_rows(), N = p.ocp.horizon();
    g.setZero(n);
    lb.setZero(n);
    ub.setZero(n);
    cl.setZero(m);
    cu.setZero(m);
    dx0 = p.x_meas - p.x[0];
    cond.feedback_vectors(dx0, g, cl, cu);
    for (int k = 0; k < N; ++k) {
      M::Input l, h;
      p.ocp.input_bounds(k, l, h);
      lb.segment<M::nu>(M::nu * k) = l - p.u[k];
      ub.segment<M::nu>(M::nu * k) = h - p.u[k];
    }
    // The slacks in use come first after the inputs; the rest are fixed at zero.
    for (int c = cond.num_inputs(); c < n; ++c) {
      lb[c] = 0.0;
      ub[c] = c < cond.num_active_variables() ? kInf : 0.0;
    }
  }
  Cond cond;
  Eigen::VectorXd g, lb, ub, cl, cu;
  M::State dx0;
};

const PointQp& point_qp(int N, int obstacles) {
  static std::map<std::pair<int, int>, PointQp> cache;
  auto it = cache.find({N, obstacles});
  if (it == cache.end()) it = cache.emplace(std::pair{N, obstacles}, PointQp(point(N, obstacles))).first;
  return it->second;
}

/// Runs `body` once per iteration under the allocation counter and reports allocations.
template <class Body>
void timed(benchmark::State& st, Body&& body, double calls_per_iteration = 1.0) {
  AllocationCounter counter;
  long allocations = 0;
  const CpuShare share;
  for (auto _ : st) {
    counter.start();
    body();
    allocations += counter.stop();
  }
  share.report(st);
  st.counters["allocs_per_iter"] = static_cast<double>(allocations) / static_cast<double>(st.iterations());
  if (calls_per_iteration != 1.0)
    st.counters["s_per_call"] =
        benchmark::Counter(calls_per_iteration * static_cast<double>(st.iterations()),
                           benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// ------------------------------------------------------------------ linearisation
void BM_Rk4Sensitivities(benchmark::State& st) {
  const FlightPoint& p = point(static_cast<int>(st.range(0)), 3);
  const int N = p.ocp.horizon();
  std::vector<M::StateJacobian> A(static_cast<std::size_t>(N));
  std::vector<M::InputJacobian> B(static_cast<std::size_t>(N));
  std::vector<M::State> xn(static_cast<std::size_t>(N));
  timed(st, [&] {
    for (int k = 0; k < N; ++k) p.ocp.integrate(p.x[k], p.u[k], xn[k], A[k], B[k]);
    benchmark::DoNotOptimize(A.data());
    benchmark::ClobberMemory();
  }, N);
}
BENCHMARK(BM_Rk4Sensitivities)->Name("Rk4Sensitivities")->ArgName("N")->Arg(10)->Arg(80);

void BM_Rk4(benchmark::State& st) {
  const FlightPoint& p = point(10, 3);
  const int N = p.ocp.horizon();
  std::vector<M::State> xn(static_cast<std::size_t>(N));
  timed(st, [&] {
    for (int k = 0; k < N; ++k) p.ocp.integrate(p.x[k], p.u[k], xn[k]);
    benchmark::DoNotOptimize(xn.data());
    benchmark::ClobberMemory();
  }, N);
}
BENCHMARK(BM_Rk4)->Name("Rk4NoSensitivities")->ArgName("N")->Arg(10);

/// The exact Hessian's parts over the horizon (RtiSolver::solve with HessianModel::exact):
/// RK4 with sensitivities and d^2 (lambda' Phi) in one pass (the quadrotor's own step; lambda of
/// a realistic size, as the multipliers of the defects have), and the cost terms' curvature
/// (Ocp::add_curvature without multipliers: perception and avoidance in closed form).
void BM_Rk4Curvature(benchmark::State& st) {
  const FlightPoint& p = point(10, 3);
  const int N = p.ocp.horizon();
  std::vector<M::StateJacobian> A(static_cast<std::size_t>(N));
  std::vector<M::InputJacobian> B(static_cast<std::size_t>(N));
  std::vector<M::State> xn(static_cast<std::size_t>(N));
  std::vector<PaperOcp::Hessian> H(static_cast<std::size_t>(N), PaperOcp::Hessian::Zero());
  auto ws = p.ocp.curvature_workspace();
  const M::State lambda = M::State::LinSpaced(-40.0, 60.0);
  timed(st, [&] {
    for (int k = 0; k < N; ++k) p.ocp.integrate(p.x[k], p.u[k], xn[k], A[k], B[k], lambda, ws, H[k]);
    benchmark::DoNotOptimize(H.data());
    benchmark::ClobberMemory();
  }, N);
}
BENCHMARK(BM_Rk4Curvature)->Name("Rk4Curvature")->ArgName("N")->Arg(10);

void BM_CostCurvature(benchmark::State& st) {
  const FlightPoint& p = point(10, static_cast<int>(st.range(0)));
  const int N = p.ocp.horizon();
  std::vector<PaperOcp::Hessian> H(static_cast<std::size_t>(N + 1), PaperOcp::Hessian::Zero());
  auto ws = p.ocp.curvature_workspace();
  const M::State zero = M::State::Zero();
  const PaperOcp::RowMultipliers no_rows{};
  timed(st, [&] {
    for (int k = 0; k <= N; ++k)
      p.ocp.add_curvature(k, p.x[k], p.u[std::min(k, N - 1)], 1.0, zero, no_rows, ws, H[static_cast<std::size_t>(k)]);
    benchmark::DoNotOptimize(H.data());
    benchmark::ClobberMemory();
  }, N + 1);
}
BENCHMARK(BM_CostCurvature)->Name("CostCurvature")->ArgName("obstacles")->Arg(0)->Arg(3);

/// Ocp::node_quadratic over the N + 1 nodes: all four residuals, their Jacobians and 2 J'J.
void BM_NodeQuadratic(benchmark::State& st) {
  const FlightPoint& p = point(10, static_cast<int>(st.range(0)));
  const int N = p.ocp.horizon();
  std::vector<PaperOcp::Quadratic> q(static_cast<std::size_t>(N + 1));
  timed(st, [&] {
    for (int k = 0; k <= N; ++k) p.ocp.node_quadratic(k, p.x[k], p.u[std::min(k, N - 1)], q[k]);
    benchmark::DoNotOptimize(q.data());
    benchmark::ClobberMemory();
  }, N + 1);
}
BENCHMARK(BM_NodeQuadratic)->Name("NodeQuadratic")->ArgName("obstacles")->Arg(0)->Arg(3)->Arg(8);

/// One term's residual and Jacobians (evaluate only, no J'J) over the nodes where it is active.
template <class Term>
void BM_Term(benchmark::State& st) {
  const FlightPoint& p = point(10, 3);
  const int N = p.ocp.horizon();
  const Term& t = p.ocp.template term<Term>();
  typename Term::Residual r;
  typename Term::JacobianX Jx;
  typename Term::JacobianU Ju;
  int active = 0;
  for (int k = 0; k <= N; ++k) active += t.active_at(p.ocp.node(k));
  timed(st, [&] {
    for (int k = 0; k <= N; ++k) {
      const NodeContext c = p.ocp.node(k);
      if (!t.active_at(c)) continue;
      detail::evaluate_term(t, c, p.ocp.environment(), p.x[k], p.u[std::min(k, N - 1)], r, &Jx, &Ju);
      benchmark::DoNotOptimize(r.data());
      benchmark::DoNotOptimize(Jx.data());
      benchmark::DoNotOptimize(Ju.data());
    }
  }, active);
}
BENCHMARK(BM_Term<NavigationCost>)->Name("Term/navigation");
BENCHMARK(BM_Term<ActionCost>)->Name("Term/action");
BENCHMARK(BM_Term<PerceptionCost>)->Name("Term/perception");
BENCHMARK(BM_Term<AvoidanceCost>)->Name("Term/avoidance_3_obstacles");

/// Ocp::path_rows (obstacle rows and their Jacobians) at nodes 1..N.
void BM_PathRows(benchmark::State& st) {
  const FlightPoint& p = point(10, static_cast<int>(st.range(0)));
  const int N = p.ocp.horizon();
  std::vector<PaperOcp::Rows> rows(static_cast<std::size_t>(N + 1));
  timed(st, [&] {
    for (int k = 1; k <= N; ++k) p.ocp.path_rows(k, p.x[k], rows[k]);
    benchmark::DoNotOptimize(rows.data());
    benchmark::ClobberMemory();
  }, N);
}
BENCHMARK(BM_PathRows)->Name("PathRows")->ArgName("obstacles")->Arg(3)->Arg(8);

/// Everything RtiSolver times as linearize_us.
void BM_Linearize(benchmark::State& st) {
  const FlightPoint& p = point(static_cast<int>(st.range(0)), 3);
  Cond c(p.ocp.horizon());
  timed(st, [&] {
    linearize(p, c);
    benchmark::DoNotOptimize(c.A.data());
    benchmark::ClobberMemory();
  });
}
BENCHMARK(BM_Linearize)->Name("Linearize")->ArgName("N")->Arg(10)->Arg(20)->Arg(40)->Arg(80)->Unit(benchmark::kMicrosecond);

// ------------------------------------------------------------------ condensing
/// Condense: H formed (the dense path's input); CondenseRiccatiFactor: its factor U instead, by
/// the Riccati recursion (what RtiSolver does by default).
template <bool kFactor>
void BM_Condense(benchmark::State& st) {
  const FlightPoint& p = point(static_cast<int>(st.range(0)), 3);
  Cond c(p.ocp.horizon());
  c.form_hessian = !kFactor;
  c.form_factor = kFactor;
  c.fit_storage();
  linearize(p, c);
  timed(st, [&] {
    c.condense(p.u);
    benchmark::DoNotOptimize(kFactor ? c.U.data() : c.H.data());
    benchmark::ClobberMemory();
  });
  st.counters["n"] = c.num_variables();
  st.counters["m_reserved"] = c.num_rows();
  st.counters["m_used"] = c.rows_used();
}
BENCHMARK(BM_Condense<false>)->Name("Condense")->ArgName("N")->Arg(10)->Arg(20)->Arg(40)->Arg(80)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Condense<true>)->Name("CondenseRiccatiFactor")->ArgName("N")->Arg(10)->Arg(20)->Arg(40)->Arg(80)->Unit(benchmark::kMicrosecond);

/// The QP's vectors for the measured state: g = g0 + F dx0 with H formed (FeedbackVectors), or,
/// with the factor alone (RtiSolver's default), ghat = ghat0 + Fhat dx0 for
/// DenseQp::solve_factored (FeedbackVectorsRiccatiFactor); the row bounds either way.
template <bool kFactor>
void BM_FeedbackVectors(benchmark::State& st) {
  const FlightPoint& p = point(static_cast<int>(st.range(0)), 3);
  const PointQp& q = point_qp(static_cast<int>(st.range(0)), 3);
  Cond c(p.ocp.horizon());
  c.form_hessian = !kFactor;
  c.form_factor = kFactor;
  c.fit_storage();
  linearize(p, c);
  c.condense(p.u);
  Eigen::VectorXd g = q.g, cl = q.cl, cu = q.cu;
  timed(st, [&] {
    if constexpr (kFactor)
      c.feedback_vectors_factored(q.dx0, g, cl, cu);
    else
      c.feedback_vectors(q.dx0, g, cl, cu);
    benchmark::DoNotOptimize(g.data());
    benchmark::ClobberMemory();
  });
}
BENCHMARK(BM_FeedbackVectors<false>)->Name("FeedbackVectors")->ArgName("N")->Arg(10)->Arg(80);
BENCHMARK(BM_FeedbackVectors<true>)->Name("FeedbackVectorsRiccatiFactor")->ArgName("N")->Arg(10)->Arg(80);

void BM_Expand(benchmark::State& st) {
  const PointQp& q = point_qp(static_cast<int>(st.range(0)), 3);
  DenseQp qp(q.cond.num_variables(), q.cond.num_rows());
  (void)qp.set_matrices(q.cond.H, DenseQp::ConstraintsTransposed{q.cond.C.transpose()});  // the full capacity: same solution
  (void)qp.solve(q.g, q.lb, q.ub, q.cl, q.cu);
  const Eigen::VectorXd z = qp.results().z;
  std::vector<M::State> dx(q.cond.A.size() + 1);
  timed(st, [&] {
    q.cond.expand(q.dx0, z, dx);
    benchmark::DoNotOptimize(dx.data());
    benchmark::ClobberMemory();
  });
}
BENCHMARK(BM_Expand)->Name("Expand")->ArgName("N")->Arg(10)->Arg(80);

// ------------------------------------------------------------------ the dense QP
/// Where each solve starts: cold (empty set), the active set of the flight's previous step
/// (what the RTI's warm start sees), or this QP's own solution (a repeated QP: 0 iterations).
enum Start : int { kCold = 0, kPreviousStep = 1, kOwnSolution = 2 };

/// The QP as RtiSolver passes it (trimmed: DenseQp::set_dimensions to the inputs, the slacks in
/// use and the rows_used() rows), or, as a what-if, at its full capacity: every slack (the unused
/// ones fixed at zero) and all num_rows() reserved rows (the unused ones with infinite bounds),
/// which is what RtiSolver passed before set_dimensions existed.
struct QpData {
  QpData(const PointQp& q, bool trimmed)
      : n(trimmed ? q.cond.num_active_variables() : q.cond.num_variables()),
        m(trimmed ? q.cond.rows_used() : q.cond.num_rows()), H(q.cond.H), U(q.cond.U), C(q.cond.C), g(q.g), lb(q.lb),
        ub(q.ub), cl(q.cl), cu(q.cu) {
    ghat = U.topLeftCorner(n, n).triangularView<Eigen::Upper>().solve(g.head(n));
  }
  int n, m;
  Eigen::MatrixXd H, U;
  Cond::RowMatrix C;  // as the condenser stores it; the QP takes its transpose as it lies
  Eigen::VectorXd g, ghat, lb, ub, cl, cu;  // ghat = U^-1 g (solve_factored)
  [[nodiscard]] DenseQp::ConstraintsTransposed rows() const { return {C.topLeftCorner(m, n).transpose()}; }
  QpStatus set(DenseQp& qp) const {
    if (qp.set_dimensions(n, m) != QpStatus::solved) return QpStatus::invalid_input;
    return qp.set_matrices(H.topLeftCorner(n, n), rows());
  }
  /// As RtiSolver prepares by default: the Riccati factor U instead of H.
  QpStatus set_factored(DenseQp& qp) const {
    if (qp.set_dimensions(n, m) != QpStatus::solved) return QpStatus::invalid_input;
    return qp.set_factored_hessian(U.topLeftCorner(n, n), rows());
  }
  QpStatus solve(DenseQp& qp) const { return qp.solve(g.head(n), lb.head(n), ub.head(n), cl.head(m), cu.head(m)); }
  /// As RtiSolver solves after set_factored(): the gradient as ghat.
  QpStatus solve_factored(DenseQp& qp) const {
    return qp.solve_factored(ghat, lb.head(n), ub.head(n), cl.head(m), cu.head(m));
  }
};

DenseQp make_qp(const QpData& d, const FlightPoint& p, int start) {
  DenseQp qp(static_cast<int>(d.H.rows()), static_cast<int>(d.C.rows()));  // the solver's capacity
  if (start == kCold) {
    qp.set_warm_start(WarmStart::cold);
  } else if (start == kPreviousStep) {
    // The solver's active set, in the capacity layout (bounds, then rows).
    (void)qp.set_warm_start(p.previous_active_set);
  } else {
    (void)d.set(qp);
    (void)d.solve(qp);
    (void)qp.set_warm_start(Eigen::VectorXi(qp.results().active_set));
  }
  if (d.set(qp) != QpStatus::solved) throw std::runtime_error("set_matrices failed");
  return qp;
}

void report_qp(benchmark::State& st, const DenseQp& qp) {
  const DenseQpResults& r = qp.results();
  st.counters["qp_iterations"] = r.iterations;
  st.counters["active_set_changes"] = r.active_set_changes;
  st.counters["working_set"] = qp.working_set_size();
  st.counters["solved"] = r.status == QpStatus::solved;
  if (r.status != QpStatus::solved) st.SkipWithError("the QP did not solve");
}

/// DenseQp::set_matrices: checks, C', Cholesky, L^-T and the refactorisation of the start set.
void BM_QpSetMatrices(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0)), start = static_cast<int>(st.range(1));
  const QpData d(point_qp(N, 3), st.range(2) != 0);
  DenseQp qp = make_qp(d, point(N, 3), start);
  timed(st, [&] { benchmark::DoNotOptimize(d.set(qp)); });
  st.counters["working_set"] = qp.working_set_size();
  st.counters["m"] = d.m;
}

/// DenseQp::set_factored_hessian: the same with the factor given (no Cholesky).
void BM_QpSetFactoredHessian(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0)), start = static_cast<int>(st.range(1));
  const QpData d(point_qp(N, 3), st.range(2) != 0);
  DenseQp qp = make_qp(d, point(N, 3), start);
  timed(st, [&] { benchmark::DoNotOptimize(d.set_factored(qp)); });
  st.counters["working_set"] = qp.working_set_size();
  st.counters["m"] = d.m;
}

/// set_matrices + solve: the QP's share of one RTI step.
void BM_QpSetAndSolve(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0)), start = static_cast<int>(st.range(1));
  const QpData d(point_qp(N, 3), st.range(2) != 0);
  DenseQp qp = make_qp(d, point(N, 3), start);
  timed(st, [&] {
    benchmark::DoNotOptimize(d.set(qp));
    benchmark::DoNotOptimize(d.solve(qp));
  });
  report_qp(st, qp);
  st.counters["m"] = d.m;
}

/// solve alone (the QP's share of feedback), matrices set once. With start 1 every solve also
/// refactorises the given set (DenseQp does so after a solve that changed it).
void BM_QpSolve(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0)), start = static_cast<int>(st.range(1));
  const QpData d(point_qp(N, 3), st.range(2) != 0);
  DenseQp qp = make_qp(d, point(N, 3), start);
  timed(st, [&] { benchmark::DoNotOptimize(d.solve(qp)); });
  report_qp(st, qp);
  st.counters["m"] = d.m;
}

/// solve alone after set_factored_hessian, with g (QpSolveFactoredHessian) or with
/// ghat = U^-1 g (QpSolveFactored, what RtiSolver passes). Starts 1 and 2 use WarmStart::given:
/// J is factorised before the solve and g itself is needed, so ghat costs one product g = U ghat
/// more (about 0.3 us at N = 10); cold starts come out even. RtiSolver's default,
/// WarmStart::previous, solves by the prepared check instead, where ghat saves the triangular
/// solve (RtiFeedback in bench_rti measures that path).
template <bool kGhat>
void BM_QpSolveFactored(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0)), start = static_cast<int>(st.range(1));
  const QpData d(point_qp(N, 3), st.range(2) != 0);
  DenseQp qp = make_qp(d, point(N, 3), start);
  if (d.set_factored(qp) != QpStatus::solved) throw std::runtime_error("set_factored_hessian failed");
  timed(st, [&] { benchmark::DoNotOptimize(kGhat ? d.solve_factored(qp) : d.solve(qp)); });
  report_qp(st, qp);
  st.counters["m"] = d.m;
}

void qp_args(benchmark::internal::Benchmark* b) {
  // start: 0 cold, 1 previous step's set, 2 own solution; trimmed: 1 = as RtiSolver (the slacks
  // and rows in use), 0 = the full capacity
  b->ArgNames({"N", "start", "trimmed"});
  for (int N : {10, 80})
    for (int s : {kCold, kPreviousStep, kOwnSolution})
      for (int t : {0, 1}) b->Args({N, s, t});
  b->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_QpSetMatrices)->Name("QpSetMatrices")->Apply(qp_args);
BENCHMARK(BM_QpSetFactoredHessian)->Name("QpSetFactoredHessian")->Apply(qp_args);
BENCHMARK(BM_QpSetAndSolve)->Name("QpSetAndSolve")->Apply(qp_args);
BENCHMARK(BM_QpSolve)->Name("QpSolve")->Apply(qp_args);
BENCHMARK(BM_QpSolveFactored<false>)->Name("QpSolveFactoredHessian")->Apply(qp_args);
BENCHMARK(BM_QpSolveFactored<true>)->Name("QpSolveFactored")->Apply(qp_args);

// ------------------------------------------------------------------ the QP alone, both paths
/// The QP of the flight point from its stage data (A, B, d, the node models and rows, as the
/// linearisation leaves them) to its solution, on both paths: path 0 full condensing with the
/// Riccati factor and DenseQp (qp_method condensed; SqpSolver's default below
/// kSqpStagewiseFromHorizon), path 1 the stage-wise Riccati recursion and StagewiseQp. warm 0:
/// cold; 1: from the last solve's active set (WarmStart::previous, as RtiSolver), the first from
/// the flight's previous step's. The figure
/// to set beside an OCP-structured QP solver's (HPIPM's factorise-and-solve, or its interior
/// point), docs/performance.md.
void BM_QpAlone(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  const bool stagewise = st.range(1) != 0;
  const bool warm = st.range(2) != 0;
  const FlightPoint& p = point(N, 3);
  const PointQp& q = point_qp(N, 3);
  Cond c(N);
  c.form_hessian = false;
  c.form_factor = !stagewise;
  c.form_rows = !stagewise;
  c.form_stagewise = stagewise;
  c.form_initial_state_part = !stagewise;
  c.fit_storage();
  linearize(p, c);
  const DenseQpSettings settings = rti_qp_defaults();
  DenseQp dqp(stagewise ? 1 : c.num_variables(), stagewise ? 0 : c.num_rows(), settings);
  StagewiseQp<Cond> sqp(c, settings);
  const int nU = c.num_inputs();
  Eigen::VectorXd g = q.g, cl = q.cl, cu = q.cu, lb = q.lb, ub = q.ub;
  const auto once = [&]() -> QpStatus {
    c.condense(p.u);
    if (stagewise) {
      if (sqp.prepare(c) != QpStatus::solved) return QpStatus::invalid_input;
      return sqp.solve(c, q.dx0, lb.head(nU), ub.head(nU));
    }
    const int na = c.num_active_variables(), mu = c.rows_used();
    if (dqp.set_dimensions(na, mu) != QpStatus::solved) return QpStatus::invalid_input;
    using View = DenseQp::MatView;
    const QpStatus ms = detail::DenseQpBorrow::factored_hessian(
        dqp, View(c.U.data(), na, na, Eigen::OuterStride<>(c.U.outerStride())),
        View(c.C.data(), na, mu, Eigen::OuterStride<>(c.C.outerStride())));
    if (ms != QpStatus::solved) return ms;
    c.feedback_vectors_factored(q.dx0, g, cl, cu);
    return dqp.solve_factored(g.head(na), lb.head(na), ub.head(na), cl.head(mu), cu.head(mu));
  };
  if (warm) {  // the first solve from the flight's previous set, then each from the last one's
    (void)dqp.set_warm_start(p.previous_active_set);
    (void)sqp.set_warm_start(p.previous_active_set);
  } else {
    dqp.set_warm_start(WarmStart::cold);
    sqp.set_warm_start(WarmStart::cold);
  }
  QpStatus status = once();  // also sizes the condenser's storage on first use
  if (warm) {
    dqp.set_warm_start(WarmStart::previous);  // as RtiSolver's QPs start
    sqp.set_warm_start(WarmStart::previous);
  }
  timed(st, [&] { status = once(); });
  const DenseQpResults& r = stagewise ? sqp.results() : dqp.results();
  st.counters["qp_iterations"] = r.iterations;
  st.counters["working_set"] = stagewise ? sqp.working_set_size() : dqp.working_set_size();
  if (stagewise) st.counters["sweeps"] = sqp.sweeps();
  if (status != QpStatus::solved) st.SkipWithError("the QP did not solve");
}
BENCHMARK(BM_QpAlone)
    ->Name("QpAlone")
    ->ArgNames({"N", "path", "warm"})
    ->ArgsProduct({{10, 20, 40, 80, 160}, {0, 1}, {0, 1}})
    ->Unit(benchmark::kMicrosecond);

// ------------------------------------------------------------------ reference points
/// Not Sightline code: one fixed-size product as the hot loops write it, `C.noalias() = A * B`
/// (Eigen sends R + K + C >= 20 to its general GEMM, with packing), against A.lazyProduct(B)
/// (coefficient-based, unrolled). 9x9x9: RK4 sensitivities, condensing's A Phi; 9x9x4: A G,
/// Q G; 9x8x9: the avoidance term's J'J.
template <int R, int K, int C, bool kLazy>
void BM_SmallProduct(benchmark::State& st) {
  Matrix<R, K> a = Matrix<R, K>::Random();
  Matrix<K, C> b = Matrix<K, C>::Random();
  Matrix<R, C> c;
  timed(st, [&] {
    benchmark::DoNotOptimize(a.data());
    benchmark::DoNotOptimize(b.data());
    if constexpr (kLazy) c.noalias() = a.lazyProduct(b);
    else c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  });
}
BENCHMARK(BM_SmallProduct<9, 9, 9, false>)->Name("Reference/Product/9x9x9/operator*");
BENCHMARK(BM_SmallProduct<9, 9, 9, true>)->Name("Reference/Product/9x9x9/lazyProduct");
BENCHMARK(BM_SmallProduct<9, 9, 4, false>)->Name("Reference/Product/9x9x4/operator*");
BENCHMARK(BM_SmallProduct<9, 9, 4, true>)->Name("Reference/Product/9x9x4/lazyProduct");
BENCHMARK(BM_SmallProduct<4, 9, 4, false>)->Name("Reference/Product/4x9x4/operator*");
BENCHMARK(BM_SmallProduct<9, 8, 9, false>)->Name("Reference/Product/9x8x9/operator*");
BENCHMARK(BM_SmallProduct<9, 8, 9, true>)->Name("Reference/Product/9x8x9/lazyProduct");

/// Not Sightline code: what Eigen's blocked Cholesky (LLT) of the same condensed H costs, and
/// with L^-T formed from it by one triangular solve, i.e. the core of set_matrices done with
/// level-3 kernels. A yardstick for DenseQp::set_matrices.
void BM_EigenLlt(benchmark::State& st) {
  const bool with_inverse = st.range(1) != 0;
  const PointQp& q = point_qp(static_cast<int>(st.range(0)), 3);
  const int n = q.cond.num_variables();
  Eigen::LLT<Eigen::MatrixXd> llt(n);
  Eigen::MatrixXd J0 = Eigen::MatrixXd::Identity(n, n);
  timed(st, [&] {
    llt.compute(q.cond.H);
    if (with_inverse) {
      J0.setIdentity();
      llt.matrixU().solveInPlace(J0);  // L' J0 = I: J0 = L^-T
    }
    benchmark::DoNotOptimize(J0.data());
    benchmark::ClobberMemory();
  });
  st.counters["ok"] = llt.info() == Eigen::Success;
}
BENCHMARK(BM_EigenLlt)->Name("Reference/EigenLlt")->ArgNames({"N", "with_inverse"})
    ->Args({10, 0})->Args({10, 1})->Args({80, 0})->Args({80, 1})->Unit(benchmark::kMicrosecond);

}  // namespace

int main(int argc, char** argv) {
  sightline_bench::check_allocation_counter();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
