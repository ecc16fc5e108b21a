#pragma once
// sightline::RtiSolver: Gauss-Newton SQP on the multiple-shooting OCP, with full condensing
// onto the inputs and the dense active-set QP.
//  - Real-time iteration: prepare() linearises and condenses around the current trajectory
//    (everything that does not need the new state); feedback(x0) solves the condensed QP for the
//    measured state and returns u_0. One feedback + one prepare per control step.
//  - solve(x0): SQP iterations to convergence with an L1-merit line search, an iteration cap
//    and a wall-clock budget.
//  - Warm start: the trajectory is shifted by the control period between steps (one node when
//    the control period equals dt) and the QP starts from the previous active set.
//  - Failure policy (docs/solver.md; its stages in solvers/failure_policy.hpp): the QP's
//    solution if it solved; else, when enabled, Ipopt on the full NLP within a CPU-time budget
//    (NlpFallback); else the last good plan advanced in time (PlanFallback); else hover. The
//    command is always finite and inside the input bounds.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "sightline/config.hpp"
#include "sightline/ocp/ocp.hpp"
#include "sightline/solvers/condensing.hpp"
#include "sightline/solvers/convexification.hpp"
#include "sightline/solvers/dense_qp.hpp"
#include "sightline/solvers/failure_policy.hpp"
#include "sightline/solvers/kkt.hpp"
#include "sightline/solvers/merit_line_search.hpp"
#include "sightline/solvers/solver_status.hpp"

namespace sightline {

namespace detail {
struct FaultInjection;  // solvers/fault_injection.hpp
}  // namespace detail

/// How the condensed QP's Hessian is factorised (docs/solver.md, section 3).
enum class QpFactorization {
  riccati,  ///< backward Riccati recursion over the stages: O(N) + O(N^2) small blocks (default)
  dense,    ///< the condensed H formed, then its dense Cholesky factorisation: O(N^3)
};

[[nodiscard]] constexpr std::string_view to_string(QpFactorization f) noexcept {
  switch (f) {
    case QpFactorization::riccati: return "riccati";
    case QpFactorization::dense: return "dense";
  }
  return "unknown";
}

/// DenseQpSettings{} with report_residuals and record_times off: RtiSettings::qp's default.
[[nodiscard]] inline DenseQpSettings rti_qp_defaults() {
  DenseQpSettings s;
  s.report_residuals = false;
  s.record_times = false;
  return s;
}

struct RtiSettings {
  double control_period = 0.01;      ///< time between feedback calls [s]; the warm start shifts by it
  double tolerance = 1e-6;           ///< solve(): bound on infeasibility and on the reduced gradient
                                     ///< of the Lagrangian, in the problem's units [-]
  int max_iterations = 200;          ///< solve(): SQP iterations [-]
  /// solve(): exact converges locally quadratically. The first QP of a call (no multipliers
  /// yet) takes the Gauss-Newton one; an exact condensed Hessian that is not positive definite
  /// is convexified (below). The real-time steps (prepare/feedback) always use Gauss-Newton.
  HessianModel solve_hessian = HessianModel::exact;
  /// solve(): what an exact condensed Hessian that is not positive definite becomes
  /// (solvers/convexification.hpp, docs/solver.md "Convexification"). Where the free inputs'
  /// block is indefinite too (or the data is not finite), the QP takes the Gauss-Newton Hessian.
  ConvexificationSettings convexification{};
  double time_budget_us = 0.0;       ///< solve(): wall-clock budget [us]; 0 = none. feedback() and
                                     ///< solve() skip the Ipopt fallback when it would not fit
  /// solve(): the L1-merit line search (solvers/merit_line_search.hpp, docs/solver.md
  /// "Globalisation").
  LineSearchSettings line_search{};
  double levenberg_marquardt = 1e-8; ///< added to the condensed Hessian's input diagonal [-]
  /// The same H either way, to rounding; riccati is the faster, increasingly so with N.
  QpFactorization qp_factorization = QpFactorization::riccati;
  /// The dense QP's settings. The default is DenseQpSettings' without the QP's residuals and
  /// objective (report_residuals off), which the RTI does not read: they would cost about a
  /// third of the QP's solve in feedback(); and without its own times (record_times off): the
  /// RTI's SolverTimings cover the QP.
  DenseQpSettings qp = rti_qp_defaults();
  /// Failure policy: try Ipopt on the full NLP when the QP fails (needs a build with Ipopt;
  /// off by default because it allocates and takes milliseconds; the nominal path does not).
  bool ipopt_fallback = false;
  double ipopt_fallback_budget_s = 0.004;  ///< CPU-time limit of one fallback solve [s]
  /// feedback()/solve(): an x0 entry beyond +-this is invalid_input like a non-finite one (an
  /// estimator's garbage would otherwise become the trajectory) [state units]
  double state_limit = 1e6;

  void validate() const {
    check::non_negative("RtiSettings.control_period", control_period);
    check::positive("RtiSettings.tolerance", tolerance);
    if (max_iterations < 1)
      throw InvalidArgument("RtiSettings.max_iterations", fmt::format("{}", max_iterations), "must be >= 1");
    check::non_negative("RtiSettings.time_budget_us", time_budget_us);
    line_search.validate("RtiSettings.line_search");
    check::non_negative("RtiSettings.levenberg_marquardt", levenberg_marquardt);
    convexification.validate("RtiSettings.convexification");
    if (solve_hessian != HessianModel::gauss_newton && solve_hessian != HessianModel::exact)
      throw InvalidArgument("RtiSettings.solve_hessian", fmt::format("{}", static_cast<int>(solve_hessian)),
                            "must be gauss_newton or exact");
    if (qp_factorization != QpFactorization::riccati && qp_factorization != QpFactorization::dense)
      throw InvalidArgument("RtiSettings.qp_factorization", fmt::format("{}", static_cast<int>(qp_factorization)),
                            "must be riccati or dense");
    check::positive("RtiSettings.ipopt_fallback_budget_s", ipopt_fallback_budget_s);
    check::positive("RtiSettings.state_limit", state_limit);
    if (ipopt_fallback && !SIGHTLINE_HAS_IPOPT)
      throw InvalidArgument("RtiSettings.ipopt_fallback", "true", "needs Sightline built with Ipopt");
    qp.validate();
  }
};

/// The result of one feedback() or solve() call.
template <int NU>
struct RtiSummary {
  SolverStatus status = SolverStatus::invalid_input;
  CommandSource source = CommandSource::hover;
  QpStatus qp_status = QpStatus::invalid_input;  ///< of the last QP
  Vector<NU> command = Vector<NU>::Zero();       ///< u_0 to apply: finite, inside the bounds
  int sqp_iterations = 0;        ///< QPs solved in this call
  int qp_iterations = 0;         ///< active-set iterations, summed
  int active_set_changes = 0;    ///< active-set changes, summed
  /// solve() with the exact Hessian: QPs whose exact condensed Hessian was not positive
  /// definite and could not be convexified, so they were condensed again with Gauss-Newton.
  int gauss_newton_fallbacks = 0;
  /// solve() with the exact Hessian: QPs whose exact condensed Hessian was not positive
  /// definite and was convexified by the last QP's active set (RtiSettings::convexification).
  int convexified_hessians = 0;
  // KKT figures. solve(): at the returned trajectory, with the last QP's multipliers.
  // feedback(): at the trajectory this step's QP was linearised at (computed in prepare(), so
  // they cost the feedback phase nothing), stationarity with the previous QP's multipliers.
  double objective = 0.0;        ///< NLP objective (costs plus slack penalties)
  double stationarity = 0.0;     ///< |reduced gradient of the Lagrangian|_inf
  double defect = 0.0;           ///< max |Phi(x_k, u_k) - x_{k+1}|_inf
  double constraint_violation = 0.0;  ///< worst path-row violation beyond its slack
  double max_slack = 0.0;        ///< largest slack in use
  double step_norm = 0.0;        ///< |step|_inf of the last QP
  SolverTimings timing{};
};

template <class OcpT>
class RtiSolver {
 public:
  static constexpr int nx = OcpT::nx;
  static constexpr int nu = OcpT::nu;
  static constexpr int ns = OcpT::max_slacks;
  using State = typename OcpT::State;
  using Input = typename OcpT::Input;
  using Slacks = typename OcpT::Slacks;
  using Summary = RtiSummary<nu>;

  explicit RtiSolver(OcpT ocp, const RtiSettings& settings = {});

  [[nodiscard]] OcpT& ocp() noexcept { return ocp_; }
  [[nodiscard]] const OcpT& ocp() const noexcept { return ocp_; }
  [[nodiscard]] const RtiSettings& settings() const noexcept { return s_; }
  [[nodiscard]] const Summary& summary() const noexcept { return sum_; }
  [[nodiscard]] const DenseQp& qp() const noexcept { return qp_; }
  [[nodiscard]] const std::vector<State>& states() const noexcept { return x_; }
  [[nodiscard]] const std::vector<Input>& inputs() const noexcept { return u_; }
  [[nodiscard]] const Slacks& slacks() const noexcept { return sl_; }
  [[nodiscard]] bool initialized() const noexcept { return initialized_; }

  /// Forgets the trajectory and the QP's active set: hover at x0 on every node.
  void reset(const State& x0);

  /// Forgets the trajectory and the QP's active set and starts from this one instead: states
  /// x_0..x_N and inputs u_0..u_{N-1} (N + 1 and N of them, finite; InvalidArgument naming the
  /// first bad entry otherwise, the solver unchanged). The slacks start at zero. The next
  /// feedback() or solve() replaces x_0 by its measured state. Allocation-free.
  void set_initial_guess(std::span<const State> xs, std::span<const Input> us);

  /// Preparation phase: applies the last feedback's step, shifts by the control period,
  /// linearises and condenses. Does nothing before the first reset()/feedback().
  /// Changes to the problem (obstacles, target, references, weights, bounds) take effect at
  /// the next prepare(); calling it again before feedback() re-linearises with them, without
  /// shifting the trajectory a second time.
  void prepare();

  /// Feedback phase: the QP for the measured state x0, and u_0. Never throws on bad data:
  /// a non-finite x0 gives invalid_input and a fallback command.
  const Summary& feedback(const State& x0);

  /// Full SQP from the current trajectory (or hover at x0 if none) to convergence.
  const Summary& solve(const State& x0);

  /// NLP objective of the current trajectory (costs plus slack penalties).
  [[nodiscard]] double objective() const;

  /// [us] what the Ipopt fallback needs of the time budget to run: its longest set-up (the NLP
  /// and Ipopt up to iteration 0) plus two of its longest iterations measured so far (timed at
  /// construction, then the longest seen); 0 without the fallback.
  [[nodiscard]] double fallback_need_us() const noexcept { return nlp_fallback_.need_us(); }
  /// Ipopt fallback solves started so far (not counting those skipped for the budget or
  /// forced to fail by fault injection (solvers/fault_injection.hpp), nor the timing solves
  /// at construction).
  [[nodiscard]] std::int64_t fallback_solves() const noexcept { return nlp_fallback_.solves(); }

  /// Changes RtiSettings::time_budget_us from the next call on (0 = none); throws
  /// InvalidArgument on a negative or non-finite value. Allocation-free.
  void set_time_budget_us(double us) {
    check::non_negative("RtiSolver.time_budget_us", us);
    s_.time_budget_us = us;
  }

 private:
  friend struct detail::FaultInjection;  // solvers/fault_injection.hpp

  using Clock = std::chrono::steady_clock;
  static double us_between(Clock::time_point t0, Clock::time_point t1) {
    return std::chrono::duration<double, std::micro>(t1 - t0).count();
  }
  static double us_since(Clock::time_point t0) { return us_between(t0, Clock::now()); }
  bool valid_state(const State& x0) const { return x0.allFinite() && x0.cwiseAbs().maxCoeff() <= s_.state_limit; }
  static const RtiSettings& validated(const RtiSettings& s) {
    s.validate();
    return s;
  }

  /// What reset() and set_initial_guess() share once x_ and u_ hold the new trajectory: zero
  /// slacks, a cold QP, nothing prepared or pending. The plan is the callers' to forget.
  void start_from_trajectory() {
    sl_.setZero();
    qp_.reset();
    initialized_ = true;
    prepared_ = false;
    step_pending_ = false;
  }

  /// x_ at x0 and u_ at hover everywhere, then start_from_trajectory(); the plan is kept.
  void restart_from_hover(const State& x0) {
    for (auto& x : x_) x = x0;
    for (auto& u : u_) u = clamp_input(0, ocp_.hover());
    start_from_trajectory();
  }

  void reset_summary() {
    const SolverTimings t = sum_.timing;
    sum_ = Summary{};
    sum_.timing = t;
  }

  Input clamp_input(int k, const Input& u) const {
    Input lb, ub;
    ocp_.input_bounds(k, lb, ub);
    return u.cwiseMax(lb).cwiseMin(ub);
  }

  static double max_slack(const Vector<ns>& s) { return s.size() ? std::max(0.0, s.maxCoeff()) : 0.0; }

  /// Linear interpolation of the trajectory `f` nodes forward (f = 1: the classic shift).
  void shift(double f) {
    if (f <= 0.0) return;
    const int whole = static_cast<int>(std::floor(f));
    const double frac = f - whole;
    auto at = [&](auto& seq, int i) -> auto& { return seq[std::min<int>(i, static_cast<int>(seq.size()) - 1)]; };
    for (int k = 0; k < N_; ++k) ut_[k] = (1.0 - frac) * at(u_, k + whole) + frac * at(u_, k + whole + 1);
    for (int k = 0; k <= N_; ++k) xt_[k] = (1.0 - frac) * at(x_, k + whole) + frac * at(x_, k + whole + 1);
    std::swap(u_, ut_);
    std::swap(x_, xt_);
  }

  /// Integration with sensitivities, node models and path rows at the current point: also the
  /// merit function's data (defects, costs, rows), see line_search(). Timed into tm from
  /// `start`; returns the clock at its end. Consecutive phases share one reading that way
  /// (docs/performance-log.md, step 35).
  Clock::time_point linearize(SolverTimings& tm, Clock::time_point start) {
    curvature_added_ = exact_hessian_;
    if (exact_hessian_) {
      linearize_exact();
    } else {
      for (int k = 0; k < N_; ++k) {
        State xn;
        ocp_.integrate(x_[k], u_[k], xn, cond_.A[k], cond_.B[k]);
        cond_.d[k] = xn - x_[k + 1];
        ocp_.node_quadratic(k, x_[k], u_[k], cond_.quad[k]);
        if (k > 0) ocp_.path_rows(k, x_[k], cond_.rows[k]);
      }
      ocp_.node_quadratic(N_, x_[N_], u_[N_ - 1], cond_.quad[N_]);
      ocp_.path_rows(N_, x_[N_], cond_.rows[N_]);
    }
    for (int s = 0; s < ns; ++s) {
      cond_.slack_used[s] = ocp_.slack_in_use(s);
      cond_.slack_l1[s] = ocp_.slack_penalty(s).l1;
      cond_.slack_l2[s] = ocp_.slack_penalty(s).l2;
      if (!cond_.slack_used[s]) sl_[s] = 0.0;
    }
    cond_.du_max = ocp_.settings().du_max;
    cond_.levenberg_marquardt = s_.levenberg_marquardt;
    const auto end = Clock::now();
    tm.linearize_us += us_between(start, end);
    return end;
  }
  void linearize(SolverTimings& tm) { linearize(tm, Clock::now()); }

  /// linearize() with the exact Hessian: the Gauss-Newton models kept (gn_, to fall back on)
  /// and the Lagrangian's curvature with the last QP's multipliers (kkt_) added to them.
  void linearize_exact() {
    const State zero = State::Zero();
    for (int k = 0; k <= N_; ++k) {
      typename OcpT::Hessian H;
      set_zero(H);
      if (k < N_) {
        State xn;
        ocp_.integrate(x_[k], u_[k], xn, cond_.A[k], cond_.B[k], kkt_.defect_multipliers()[k + 1], cws_, H);
        cond_.d[k] = xn - x_[k + 1];
      }
      const Input& u = k < N_ ? u_[k] : u_[N_ - 1];
      auto& q = cond_.quad[k];
      ocp_.node_quadratic(k, x_[k], u, q);
      if (k > 0) ocp_.path_rows(k, x_[k], cond_.rows[k]);
      gn_[k] = q;
      ocp_.add_curvature(k, x_[k], u, 1.0, zero, kkt_.row_multipliers()[k], cws_, H);
      q.Q += H.template topLeftCorner<nx, nx>();
      if (k < N_) {
        q.S += H.template bottomLeftCorner<nu, nx>();
        q.R += H.template bottomRightCorner<nu, nu>();
      }
    }
  }

  /// Condenses the last linearize() and gives the QP its matrices. An exact Hessian that is not
  /// positive definite on the condensed variables is convexified (RtiSettings::convexification)
  /// or, where that fails, replaced by Gauss-Newton for this QP. Timed as linearize().
  Clock::time_point condense(SolverTimings& tm, Clock::time_point start) {
    condense_once();
    if (matrix_status_ == QpStatus::not_convex && curvature_added_ &&
        s_.convexification.method == Convexification::active_set)
      convexify();
    if (matrix_status_ == QpStatus::not_convex && curvature_added_) {
      // The same linearisation with the Gauss-Newton models: only what depends on them is
      // condensed again (the sensitivities and the rows stay).
      for (int k = 0; k <= N_; ++k) cond_.quad[k] = gn_[k];
      curvature_added_ = false;
      ++sum_.gauss_newton_fallbacks;
      cond_.recondense_quadratic();
      load_qp();
    }
    const auto end = Clock::now();
    tm.condense_us += us_between(start, end);
    return end;
  }

  /// Convexification::active_set (solvers/convexification.hpp) by the last QP's active set:
  /// curvature along its active path rows and its inputs at a bound (kkt_'s multipliers),
  /// condensed again once; nothing (matrix_status_ stays not_convex, and the Gauss-Newton Hessian
  /// follows) where the Hessian is indefinite on the free inputs.
  void convexify() {
    const ConvexificationSettings& c = s_.convexification;
    cond_.convexify_active_rows(c.row_weight, kkt_.row_multipliers());
    const std::span<const double> at_bound(kkt_.bound_multipliers().data(),
                                           static_cast<std::size_t>(cond_.num_inputs()));
    if (cond_.convexify_inputs(c.pivot_floor, c.bound_shift, at_bound) < 0) return;
    cond_.recondense_quadratic();
    load_qp();
    if (matrix_status_ == QpStatus::solved) ++sum_.convexified_hessians;
  }

  void condense(SolverTimings& tm) { condense(tm, Clock::now()); }

  void condense_once() {
    cond_.condense(u_);
    load_qp();
  }

  void load_qp() {
    // The QP gets only the slacks and rows in use (the condenser compacts them to the front).
    const int na = cond_.num_active_variables(), mu = cond_.rows_used();
    matrix_status_ = qp_.set_dimensions(na, mu);
    // riccati: the condenser's factor U U' = H, which the QP reads where it lies (borrowed: U
    // and C change only in the next condense(), which comes back here); dense: H, which the
    // condenser writes symmetric (only its lower triangle needs reading). C is row-major: the
    // QP takes its transpose as it lies.
    if (matrix_status_ != QpStatus::solved) return;
    if (s_.qp_factorization == QpFactorization::riccati) {
      using View = DenseQp::MatView;
      matrix_status_ = detail::DenseQpBorrow::factored_hessian(
          qp_, View(cond_.U.data(), na, na, Eigen::OuterStride<>(cond_.U.outerStride())),
          View(cond_.C.data(), na, mu, Eigen::OuterStride<>(cond_.C.outerStride())));
    } else {
      const DenseQp::ConstraintsTransposed C{cond_.C.topLeftCorner(mu, na).transpose()};
      matrix_status_ = qp_.set_matrices(cond_.H.topLeftCorner(na, na), C, HessianTriangle::lower);
    }
  }

  QpStatus solve_qp(const State& dx0) {
    if (matrix_status_ != QpStatus::solved) {
      sum_.qp_status = matrix_status_;
      return matrix_status_;
    }
    // riccati: the gradient in the factor's coordinates (no triangular solve in the QP).
    const bool factored = s_.qp_factorization == QpFactorization::riccati;
    if (factored)
      cond_.feedback_vectors_factored(dx0, g_, cl_, cu_);
    else
      cond_.feedback_vectors(dx0, g_, cl_, cu_);
    const int nU = cond_.num_inputs();
    for (int k = 0; k < N_; ++k) {
      Input lb, ub;
      ocp_.input_bounds(k, lb, ub);
      lb_.template segment<nu>(nu * k) = lb - u_[k];
      ub_.template segment<nu>(nu * k) = ub - u_[k];
    }
    const int na = cond_.num_active_variables(), mu = cond_.rows_used();
    lb_.segment(nU, na - nU).setZero();
    ub_.segment(nU, na - nU).setConstant(kInf);
    QpStatus qs = factored ? qp_.solve_factored(g_.head(na), lb_.head(na), ub_.head(na), cl_.head(mu), cu_.head(mu))
                           : qp_.solve(g_.head(na), lb_.head(na), ub_.head(na), cl_.head(mu), cu_.head(mu));
    if (forced_qp_failures_ > 0) {  // solvers/fault_injection.hpp
      --forced_qp_failures_;
      if (qs == QpStatus::solved) qs = QpStatus::max_iterations;
    }
    const DenseQpResults& r = qp_.results();
    sum_.qp_status = qs;
    sum_.sqp_iterations += 1;
    sum_.qp_iterations += r.iterations;
    sum_.active_set_changes += r.active_set_changes;
    kkt_.store_bound_multipliers(cond_, r);
    if (qs == QpStatus::solved) {
      if (!r.z.allFinite()) return sum_.qp_status = QpStatus::invalid_input;
      z_.head(nU) = r.z.head(nU);
      for (int s = 0; s < ns; ++s) {
        const int c = cond_.slack_column(s);
        z_[nU + s] = c >= 0 ? r.z[nU + c] : 0.0;
      }
    }
    return qs;
  }

  /// x += alpha dx, u += alpha du, s += alpha (s_qp - s).
  void apply_step(double alpha) {
    if (step_pending_) cond_.expand(dx0_, z_, dx_);
    for (int k = 0; k <= N_; ++k) x_[k] += alpha * dx_[k];
    for (int k = 0; k < N_; ++k) u_[k] += alpha * z_.template segment<nu>(nu * k);
    sl_ += alpha * (z_.template tail<ns>() - sl_);
  }

  /// (xo, uo, so) = (x, u, s) + alpha (dx, du, s_qp - s): the same numbers as apply_step().
  void step_from(double alpha, const std::vector<State>& x, const std::vector<Input>& u, const Slacks& sl,
                 std::vector<State>& xo, std::vector<Input>& uo, Slacks& so) const {
    for (int k = 0; k <= N_; ++k) xo[k] = x[k] + alpha * dx_[k];
    for (int k = 0; k < N_; ++k) uo[k] = u[k] + alpha * z_.template segment<nu>(nu * k);
    so = sl + alpha * (z_.template tail<ns>() - sl);
  }

  double step_norm() const {
    double n = z_.head(cond_.num_inputs()).cwiseAbs().maxCoeff();
    for (const auto& d : dx_) n = std::max(n, d.cwiseAbs().maxCoeff());
    return std::max(n, (z_.template tail<ns>() - sl_).cwiseAbs().maxCoeff());
  }

  double objective_of(const std::vector<State>& x, const std::vector<Input>& u, const Slacks& sl) const {
    double f = 0.0;
    for (int k = 0; k < N_; ++k) f += ocp_.node_cost(k, x[k], u[k]);
    return f + ocp_.node_cost(N_, x[N_], u[N_ - 1]) + ocp_.slack_cost(sl);
  }

  /// L1 norm of the defects and of the path-row violations (x_0 is fixed in solve()).
  double infeasibility_l1(const std::vector<State>& x, const std::vector<Input>& u, const Slacks& sl) const {
    double c = 0.0;
    for (int k = 0; k < N_; ++k) {
      State xn;
      ocp_.integrate(x[k], u[k], xn);
      c += (xn - x[k + 1]).template lpNorm<1>();
      c += std::max(0.0, ocp_.path_violation(k + 1, x[k + 1], sl));
    }
    return c;
  }

  // The same figures at the current point from its linearisation, without evaluating the model
  // again, and bitwise equal to objective_of() and infeasibility_l1(): node_quadratic()'s cost
  // sums the same |r|^2 in the same order as node_cost() (a term's residual does not depend on
  // whether its Jacobians are asked for), Rk4 with sensitivities computes the same Phi(x_k, u_k)
  // as without, so cond_.d[k] is the defect, and path_rows() gives the same rows with or
  // without their Jacobian (path_violation() is row_violation() of them). Sums run in the same
  // order. Test: RtiSolver.MeritFromTheLinearizationIsTheDirectEvaluation. Not with FMA
  // contraction (SIGHTLINE_NATIVE): there the RK4 overloads differ in the last bit.
  double objective_at_linearization() const {
    double f = 0.0;
    for (int k = 0; k < N_; ++k) f += cond_.quad[k].cost;
    return f + cond_.quad[N_].cost + ocp_.slack_cost(sl_);
  }
  double infeasibility_l1_at_linearization() const {
    double c = 0.0;
    for (int k = 0; k < N_; ++k) {
      c += cond_.d[k].template lpNorm<1>();
      c += std::max(0.0, OcpT::row_violation(cond_.rows[k + 1], sl_));
    }
    return c;
  }
  /// max_k |d_k|_inf and the worst path-row violation beyond its slack.
  double infeasibility_at_linearization() const {
    double v = 0.0;
    for (int k = 0; k < N_; ++k) {
      v = std::max(v, cond_.d[k].cwiseAbs().maxCoeff());
      v = std::max(v, OcpT::row_violation(cond_.rows[k + 1], sl_));
    }
    return v;
  }

  /// Backtracking along the QP step on the L1 merit function (merit_, merit_line_search.hpp).
  /// phi(0) comes from the linearisation at the current point. The full step is evaluated by
  /// linearising there (phi(1) from that data): when it is accepted, as it is near the
  /// solution, that is the next iteration's linearisation. Otherwise the current point comes
  /// back and the shorter steps are evaluated directly (objective_of(), infeasibility_l1(): the
  /// same numbers, without the sensitivities). Returns true when the new point is linearised.
  bool line_search() {
    const DenseQpResults& r = qp_.results();
    const double ymax = std::max(r.y_row.size() ? r.y_row.cwiseAbs().maxCoeff() : 0.0, store_multipliers());
    // Directional derivative of f along the step: the GN model's gradient is exact.
    double df = 0.0;
    for (int k = 0; k < N_; ++k)
      df += cond_.quad[k].q.dot(dx_[k]) + cond_.quad[k].r.dot(z_.template segment<nu>(nu * k));
    df += cond_.quad[N_].q.dot(dx_[N_]);
    for (int s = 0; s < ns; ++s)
      if (cond_.slack_used[s])
        df += (cond_.slack_l1[s] + 2.0 * cond_.slack_l2[s] * sl_[s]) * (z_[cond_.num_inputs() + s] - sl_[s]);
    merit_.begin_step(objective_at_linearization(), infeasibility_l1_at_linearization(), df, ymax);
    const LineSearchSettings& ls = s_.line_search;
    // alpha = 1: the current point moves to xt_/ut_/s0 and the full step becomes the iterate.
    std::swap(x_, xt_);
    std::swap(u_, ut_);
    const Slacks s0 = sl_;
    step_from(1.0, xt_, ut_, s0, x_, u_, sl_);
    linearize(sum_.timing);
    if (ls.max_backtracks == 0 || merit_.accepts(objective_at_linearization(), infeasibility_l1_at_linearization(), 1.0))
      return true;
    std::swap(x_, xt_);
    std::swap(u_, ut_);
    sl_ = s0;
    double alpha = ls.backtrack;
    for (int i = 1; i < ls.max_backtracks; ++i) {
      Slacks st;
      step_from(alpha, x_, u_, sl_, xt_, ut_, st);
      if (merit_.accepts(objective_of(xt_, ut_, st), infeasibility_l1(xt_, ut_, st), alpha)) break;
      alpha *= ls.backtrack;
    }
    apply_step(alpha);
    return false;
  }

  /// The last QP's multipliers in the full layout (kkt_); returns |lambda|_inf.
  double store_multipliers() { return kkt_.store_multipliers(cond_, qp_.results(), dx_, z_); }
  /// KKT figures at the current linearisation (kkt.hpp); `condensed`: its QP is condensed.
  void kkt_at_linearization(KktFigures& out, bool condensed = true) {
    kkt_.figures(ocp_, cond_, qp_.results(), sl_, condensed, out);
  }

  /// Final KKT figures of solve(), at the last linearisation (the returned trajectory), which
  /// solve() leaves uncondensed.
  void finish_solve() {
    KktFigures k;
    kkt_at_linearization(k, false);
    sum_.objective = objective_at_linearization();  // summed as objective() is: the same double
    sum_.stationarity = k.stationarity;
    sum_.defect = k.defect;
    sum_.constraint_violation = k.constraint_violation;
    sum_.max_slack = max_slack(sl_);
  }

  void record_plan() {
    plans_.record([&](int k) {
      return Input(u_[k] + (step_pending_ ? Input(z_.template segment<nu>(nu * k)) : Input::Zero()));
    });
  }

  /// After a failed QP: keep the trajectory if it is finite and the QP's data was, else restart
  /// from hover at x0 (re-linearising where the data was non-finite or the Hessian not convex
  /// would fail again on every step); either way the QP starts cold next time so a bad active
  /// set is not inherited.
  void recover_after_failure(const State& x0) {
    step_pending_ = false;
    bool finite = sum_.qp_status != QpStatus::invalid_input && sum_.qp_status != QpStatus::not_convex;
    for (const auto& x : x_) finite = finite && x.allFinite();
    for (const auto& u : u_) finite = finite && u.allFinite();
    if (!finite || !sl_.allFinite()) restart_from_hover(x0);  // the fallback still needs the plan
    qp_.reset();
  }

  /// The failure policy's second stage (NlpFallback): Ipopt on the full NLP from the current
  /// trajectory, within the step's budget (`spent_us` of it used before t0, e.g. by
  /// prepare()). On success its solution becomes the trajectory (the next RTI continues from it).
  bool fallback_solve(const State& x0, Clock::time_point t0, double spent_us = 0.0) {
    if (!nlp_fallback_.solve(ocp_, x0, x_, u_, sl_, xt_, ut_, s_.time_budget_us, spent_us, t0)) return false;
    qp_.reset();
    sum_.command = clamp_input(0, u_[0]);
    sum_.source = CommandSource::fallback_solver;
    step_pending_ = false;
    record_plan();
    ocp_.set_last_input(sum_.command);
    return true;
  }

  /// The failure policy's command: the last good plan at its current age, else hover.
  void fall_back() {
    if (const std::optional<Input> u = plans_.input()) {
      sum_.command = clamp_input(0, *u);
      sum_.source = CommandSource::previous_plan;
      ocp_.set_last_input(sum_.command);
      return;
    }
    sum_.command = clamp_input(0, ocp_.hover());
    sum_.source = CommandSource::hover;
    ocp_.set_last_input(sum_.command);
  }

  OcpT ocp_;
  RtiSettings s_;
  int N_;
  Condenser<nx, nu, ns, OcpT::max_rows, OcpT::max_two_sided_rows> cond_;
  DenseQp qp_;
  QpStatus matrix_status_ = QpStatus::invalid_input;
  std::vector<State> x_, xt_, dx_;
  std::vector<Input> u_, ut_;
  Slacks sl_;
  State dx0_ = State::Zero();
  Eigen::VectorXd g_, lb_, ub_, cl_, cu_, z_;  // z_: full layout (every slack)
  Summary sum_{};
  KktFigures prep_kkt_{};
  PlanFallback<nu> plans_;          // the failure policy's last good plan
  NlpFallback<OcpT> nlp_fallback_;  // and its optional Ipopt stage
  L1MeritLineSearch merit_;  // solve()'s globalisation
  // solve()'s exact Hessian: on for its linearisations; the multipliers it uses; the
  // Gauss-Newton models to fall back on.
  bool exact_hessian_ = false;
  bool curvature_added_ = false;
  KktRecovery<OcpT, decltype(cond_)> kkt_;  // multipliers and KKT figures
  std::vector<typename OcpT::Quadratic> gn_;
  typename OcpT::CurvatureWorkspace cws_;
  bool initialized_ = false;
  bool prepared_ = false;
  bool step_pending_ = false;
  int forced_qp_failures_ = 0;  // solvers/fault_injection.hpp
};

// Out of class, so that `extern template class RtiSolver<...>` (solvers/paper_rti_solver.hpp)
// keeps the translation units that include it from instantiating the solver again.
template <class OcpT>
RtiSolver<OcpT>::RtiSolver(OcpT ocp, const RtiSettings& settings)
    : ocp_(std::move(ocp)), s_(validated(settings)), N_(ocp_.horizon()), cond_(N_),
      qp_(cond_.num_variables(), cond_.num_rows(), s_.qp), merit_(s_.line_search) {
  x_.assign(N_ + 1, State::Zero());
  u_.assign(N_, ocp_.hover());
  dx_.assign(N_ + 1, State::Zero());
  xt_ = x_;
  ut_ = u_;
  plans_ = PlanFallback<nu>(N_, ocp_.dt());
  gn_.resize(N_ + 1);
  cws_ = ocp_.curvature_workspace();
  cond_.form_hessian = s_.qp_factorization == QpFactorization::dense;
  cond_.form_factor = s_.qp_factorization == QpFactorization::riccati;
  cond_.fit_storage();  // only the matrix the QP takes (H or its factor U) is kept
  const int n = cond_.num_variables(), m = cond_.num_rows();
  g_.setZero(n);
  lb_.setZero(n);
  ub_.setZero(n);
  cl_.setZero(m);
  cu_.setZero(m);
  z_.setZero(n);
  kkt_ = KktRecovery<OcpT, decltype(cond_)>(N_, n);
  sl_.setZero();
  if (s_.ipopt_fallback) nlp_fallback_ = NlpFallback<OcpT>(ocp_, s_.ipopt_fallback_budget_s);
}

template <class OcpT>
void RtiSolver<OcpT>::reset(const State& x0) {
  check::finite("RtiSolver.reset.x0", x0);
  restart_from_hover(x0);
  plans_.forget();
}

template <class OcpT>
void RtiSolver<OcpT>::set_initial_guess(std::span<const State> xs, std::span<const Input> us) {
  if (static_cast<int>(xs.size()) != N_ + 1)
    throw InvalidArgument("RtiSolver.initial_guess.states", fmt::format("{} states", xs.size()),
                          fmt::format("must be N + 1 = {}", N_ + 1));
  if (static_cast<int>(us.size()) != N_)
    throw InvalidArgument("RtiSolver.initial_guess.inputs", fmt::format("{} inputs", us.size()),
                          fmt::format("must be N = {}", N_));
  for (std::size_t k = 0; k < xs.size(); ++k)
    if (!xs[k].allFinite()) check::finite(fmt::format("RtiSolver.initial_guess.states[{}]", k), xs[k]);
  for (std::size_t k = 0; k < us.size(); ++k)
    if (!us[k].allFinite()) check::finite(fmt::format("RtiSolver.initial_guess.inputs[{}]", k), us[k]);
  std::copy(xs.begin(), xs.end(), x_.begin());
  std::copy(us.begin(), us.end(), u_.begin());
  start_from_trajectory();
  plans_.forget();
}

template <class OcpT>
void RtiSolver<OcpT>::prepare() {
  const auto t0 = Clock::now();
  if (!initialized_) return;
  SolverTimings& tm = sum_.timing;
  tm = SolverTimings{};
  // One clock reading per phase boundary (linearize()): the step and the shift are expand_us.
  if (step_pending_) {
    apply_step(1.0);
    step_pending_ = false;
  }
  if (!prepared_) shift(s_.control_period / ocp_.dt());
  const auto t = Clock::now();
  tm.expand_us = us_between(t0, t);
  condense(tm, linearize(tm, t));
  kkt_at_linearization(prep_kkt_);
  prepared_ = true;
  tm.total_us = us_since(t0);
}

template <class OcpT>
auto RtiSolver<OcpT>::feedback(const State& x0) -> const Summary& {
  const auto t0 = Clock::now();
  SolverTimings prep = sum_.timing;
  reset_summary();
  plans_.age_by(s_.control_period);
  if (!valid_state(x0)) {
    sum_.status = SolverStatus::invalid_input;
    fall_back();
    sum_.timing.total_us = us_since(t0);
    return sum_;
  }
  if (!initialized_) reset(x0);
  if (!prepared_) {
    prepare();
    prep = SolverTimings{};  // counted in this call's total
  }
  const State dx0 = x0 - x_[0];
  const auto tq = Clock::now();
  const QpStatus qs = solve_qp(dx0);
  sum_.timing.qp_us = us_since(tq);
  sum_.timing.linearize_us = prep.linearize_us;
  sum_.timing.condense_us = prep.condense_us;
  sum_.timing.expand_us = prep.expand_us;
  sum_.objective = prep_kkt_.objective;
  sum_.stationarity = prep_kkt_.stationarity;
  sum_.defect = prep_kkt_.defect;
  sum_.constraint_violation = prep_kkt_.constraint_violation;
  prepared_ = false;
  if (qs == QpStatus::solved) {
    dx0_ = dx0;
    step_pending_ = true;
    Input u0 = u_[0] + z_.template head<nu>();
    sum_.command = clamp_input(0, u0);
    sum_.source = CommandSource::optimal;
    sum_.status = SolverStatus::solved;
    sum_.max_slack = max_slack(z_.template tail<ns>());
    record_plan();
    ocp_.set_last_input(sum_.command);
  } else {
    sum_.status = qs == QpStatus::primal_infeasible ? SolverStatus::infeasible : SolverStatus::qp_failed;
    recover_after_failure(x0);
    if (!fallback_solve(x0, t0, prep.total_us)) fall_back();
  }
  sum_.timing.total_us = us_since(t0);
  return sum_;
}

template <class OcpT>
auto RtiSolver<OcpT>::solve(const State& x0) -> const Summary& {
  const auto t0 = Clock::now();
  reset_summary();
  sum_.timing = SolverTimings{};
  if (!valid_state(x0)) {
    sum_.status = SolverStatus::invalid_input;
    fall_back();
    return sum_;
  }
  if (!initialized_) reset(x0);
  if (step_pending_) {
    apply_step(1.0);
    step_pending_ = false;
  }
  x_[0] = x0;
  merit_.start();
  sum_.status = SolverStatus::max_iterations;
  // The exact Hessian needs multipliers: the first QP of a call has none and is Gauss-Newton.
  exact_hessian_ = false;
  const State zero = State::Zero();
  bool have_multipliers = false;
  bool linearized = false;  // by the line search, at its accepted full step
  // x_0 is fixed here, so dx0 = 0 in every QP: no condensation needs the initial state's part
  // (restored below; feedback() after solve() condenses again: prepared_ is false).
  cond_.form_initial_state_part = false;
  for (int it = 0;; ++it) {
    if (!linearized) linearize(sum_.timing);
    // Converged when the new point is feasible and stationary with the last multipliers. The
    // test needs no condensation (stationarity_before_condensing), so the last linearisation,
    // and one that max_iterations or the time budget ends at, is never condensed.
    if (have_multipliers && infeasibility_at_linearization() <= s_.tolerance) {
      const auto tc = Clock::now();
      const double stat = kkt_.stationarity_before_condensing(cond_, qp_.results(), sl_);
      sum_.timing.condense_us += us_since(tc);
      if (stat <= s_.tolerance) {
        sum_.status = SolverStatus::solved;
        break;
      }
    }
    if (it == s_.max_iterations) break;
    if (s_.time_budget_us > 0.0 && us_since(t0) > s_.time_budget_us) {
      sum_.status = SolverStatus::time_budget;
      break;
    }
    condense(sum_.timing);
    const auto tq = Clock::now();
    const QpStatus qs = solve_qp(zero);
    sum_.timing.qp_us += us_since(tq);
    if (qs != QpStatus::solved) {
      sum_.status = qs == QpStatus::primal_infeasible ? SolverStatus::infeasible : SolverStatus::qp_failed;
      break;
    }
    have_multipliers = true;
    exact_hessian_ = s_.solve_hessian == HessianModel::exact;  // from the next linearisation on
    const auto te = Clock::now();
    dx0_ = zero;
    cond_.expand(dx0_, z_, dx_);
    sum_.step_norm = step_norm();
    const double linearize_us = sum_.timing.linearize_us;
    if (s_.line_search.enabled) {
      linearized = line_search();
    } else {
      if (exact_hessian_) store_multipliers();
      apply_step(1.0);
      linearized = false;
    }
    // The line search's linearisation is the next iteration's: counted in linearize_us only.
    sum_.timing.expand_us += us_since(te) - (sum_.timing.linearize_us - linearize_us);
  }
  cond_.form_initial_state_part = true;
  prepared_ = false;
  exact_hessian_ = false;
  finish_solve();
  if (sum_.status == SolverStatus::time_budget && !have_multipliers) {
    // The budget ran out before this call's first QP: its iterate is the initial guess, not a
    // solution, and no time is left for the fallback solver.
    fall_back();
  } else if (sum_.status == SolverStatus::solved || sum_.status == SolverStatus::max_iterations ||
             sum_.status == SolverStatus::time_budget) {
    sum_.command = clamp_input(0, u_[0]);
    sum_.source = CommandSource::optimal;
    record_plan();
    ocp_.set_last_input(sum_.command);
  } else {
    recover_after_failure(x0);
    if (!fallback_solve(x0, t0)) fall_back();
  }
  sum_.timing.total_us = us_since(t0);
  return sum_;
}

template <class OcpT>
double RtiSolver<OcpT>::objective() const {
  return objective_of(x_, u_, sl_);
}

}  // namespace sightline
