#pragma once
// sightline::ShootingSolver: what the two Newton-type methods on the multiple-shooting OCP
// share. The iterate (states, inputs, slacks), its linearisation (Gauss-Newton, or the exact
// Hessian with its convexification), the QP (full condensing onto the inputs and the dense
// active-set QP, or the stage-wise QP on the Riccati recursion: RtiSettings::qp_method), and
// the failure policy's stages (solvers/failure_policy.hpp: the last good
// plan, the optional Ipopt fallback, hover). The methods are its two subclasses, each in its
// own header:
//  - RtiSolver (solvers/rti_solver.hpp): the real-time iteration, prepare() then feedback(x0)
//    at every control step, warm-started by shifting the trajectory;
//  - SqpSolver (solvers/sqp_solver.hpp): SQP to convergence, solve(x0), globalised by an
//    L1-merit line search (solvers/merit_line_search.hpp).
// The KKT figures and multipliers are KktRecovery's (solvers/kkt.hpp). A solver hands its
// trajectory to another through set_initial_guess(states(), inputs()).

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
#include "sightline/solvers/solver_settings.hpp"
#include "sightline/solvers/solver_status.hpp"
#include "sightline/solvers/stagewise_qp.hpp"

namespace sightline {

namespace detail {
struct FaultInjection;  // solvers/fault_injection.hpp
}  // namespace detail

/// The result of one feedback() (RtiSolver) or solve() (SqpSolver) call.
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
  /// The stage-wise path: QPs re-solved on the condensed path because StagewiseQp could not
  /// certify its result (RtiSettings::stagewise_fallback).
  int condensed_fallbacks = 0;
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
class ShootingSolver {
 public:
  static constexpr int nx = OcpT::nx;
  static constexpr int nu = OcpT::nu;
  static constexpr int ns = OcpT::max_slacks;
  using State = typename OcpT::State;
  using Input = typename OcpT::Input;
  using Slacks = typename OcpT::Slacks;
  using Summary = RtiSummary<nu>;
  using Cond = Condenser<nx, nu, ns, OcpT::max_rows, OcpT::max_two_sided_rows>;

  [[nodiscard]] OcpT& ocp() noexcept { return ocp_; }
  [[nodiscard]] const OcpT& ocp() const noexcept { return ocp_; }
  [[nodiscard]] const RtiSettings& settings() const noexcept { return s_; }
  [[nodiscard]] const Summary& summary() const noexcept { return sum_; }
  /// The condensed path's QP (on the stage-wise path: its fallback's, or of one unused
  /// variable without the fallback).
  [[nodiscard]] const DenseQp& qp() const noexcept { return qp_; }
  /// The last QP's results, from whichever path solved it.
  [[nodiscard]] const DenseQpResults& qp_results() const noexcept {
    return stagewise_ && !dense_fallback_used_ ? sw_qp_.results() : qp_.results();
  }
  /// Whether the QPs are the stage-wise ones (RtiSettings::qp_method for this horizon).
  [[nodiscard]] bool stagewise_qp() const noexcept { return stagewise_; }
  /// The stage-wise path's QP (meaningful when stagewise_qp()).
  [[nodiscard]] const StagewiseQp<Cond>& stagewise() const noexcept { return sw_qp_; }
  [[nodiscard]] const std::vector<State>& states() const noexcept { return x_; }
  [[nodiscard]] const std::vector<Input>& inputs() const noexcept { return u_; }
  [[nodiscard]] const Slacks& slacks() const noexcept { return sl_; }
  [[nodiscard]] bool initialized() const noexcept { return initialized_; }

  /// Forgets the trajectory and the QP's active set: hover at x0 on every node.
  void reset(const State& x0);

  /// Forgets the trajectory and the QP's active set and starts from this one instead: states
  /// x_0..x_N and inputs u_0..u_{N-1} (N + 1 and N of them, finite; InvalidArgument naming the
  /// first bad entry otherwise, the solver unchanged). The slacks start at zero. The next
  /// feedback() (RtiSolver) or solve() (SqpSolver) replaces x_0 by its measured state.
  /// Allocation-free.
  void set_initial_guess(std::span<const State> xs, std::span<const Input> us);

  /// set_initial_guess() with a trajectory solved elsewhere (another solver's) whose first input
  /// `command` is being applied now: its inputs also become the failure policy's last good plan
  /// (of age 0) and `command` the problem's last input, as if this solver had solved it. Throws
  /// as set_initial_guess() does (and on a non-finite command), the solver unchanged.
  /// Allocation-free.
  void adopt_solution(std::span<const State> xs, std::span<const Input> us, const Input& command) {
    if (!command.allFinite()) check::finite(fmt::format("{}.adopt_solution.command", name_), command);
    set_initial_guess(xs, us);
    plans_.record([&](int k) { return u_[static_cast<std::size_t>(k)]; });
    ocp_.set_last_input(command);
  }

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
    if (!(us >= 0.0) || !std::isfinite(us)) check::non_negative(fmt::format("{}.time_budget_us", name_), us);
    s_.time_budget_us = us;
  }

 protected:
  friend struct detail::FaultInjection;  // solvers/fault_injection.hpp

  /// Builds the storage of every step (nothing is allocated after this); validates the
  /// settings. `name` (RtiSolver, SqpSolver) begins the field names of its errors.
  /// `to_convergence`: SqpSolver's (RtiSettings::stagewise_qp).
  ShootingSolver(OcpT ocp, const RtiSettings& settings, std::string_view name, bool to_convergence);
  ~ShootingSolver() = default;
  ShootingSolver(const ShootingSolver&) = default;
  ShootingSolver(ShootingSolver&&) noexcept = default;
  ShootingSolver& operator=(const ShootingSolver&) = default;
  ShootingSolver& operator=(ShootingSolver&&) noexcept = default;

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
    reset_qp();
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

  /// NLP objective of a trajectory: costs plus slack penalties.
  double objective_of(const std::vector<State>& x, const std::vector<Input>& u, const Slacks& sl) const {
    double f = 0.0;
    for (int k = 0; k < N_; ++k) f += ocp_.node_cost(k, x[k], u[k]);
    return f + ocp_.node_cost(N_, x[N_], u[N_ - 1]) + ocp_.slack_cost(sl);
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

  /// Integration with sensitivities, node models and path rows at the current point: also the
  /// merit function's data (defects, costs, rows), see SqpSolver's line search. Timed into tm from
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

  void reset_qp() {
    qp_.reset();
    sw_qp_.reset();
  }

  void load_qp() {
    if (stagewise_) {
      matrix_status_ = sw_qp_.prepare(cond_);
      return;
    }
    matrix_status_ = load_dense();
  }

  /// The condensed QP into DenseQp (the condensed path; the stage-wise path's fallback).
  QpStatus load_dense() {
    QpStatus matrix_status = QpStatus::invalid_input;
    // The QP gets only the slacks and rows in use (the condenser compacts them to the front).
    const int na = cond_.num_active_variables(), mu = cond_.rows_used();
    matrix_status = qp_.set_dimensions(na, mu);
    // riccati: the condenser's factor U U' = H, which the QP reads where it lies (borrowed: U
    // and C change only in the next condense(), which comes back here); dense: H, which the
    // condenser writes symmetric (only its lower triangle needs reading). C is row-major: the
    // QP takes its transpose as it lies.
    if (matrix_status != QpStatus::solved) return matrix_status;
    if (cond_.form_factor) {
      using View = DenseQp::MatView;
      return detail::DenseQpBorrow::factored_hessian(
          qp_, View(cond_.U.data(), na, na, Eigen::OuterStride<>(cond_.U.outerStride())),
          View(cond_.C.data(), na, mu, Eigen::OuterStride<>(cond_.C.outerStride())));
    }
    const DenseQp::ConstraintsTransposed C{cond_.C.topLeftCorner(mu, na).transpose()};
    return qp_.set_matrices(cond_.H.topLeftCorner(na, na), C, HessianTriangle::lower);
  }

  /// The condensed QP's solve (its matrices loaded): DenseQp with the condenser's vectors for dx0.
  QpStatus solve_dense(const State& dx0) {
    // riccati: the gradient in the factor's coordinates (no triangular solve in the QP).
    const bool factored = cond_.form_factor;
    if (factored)
      cond_.feedback_vectors_factored(dx0, g_, cl_, cu_);
    else
      cond_.feedback_vectors(dx0, g_, cl_, cu_);
    const int nU = cond_.num_inputs(), na = cond_.num_active_variables(), mu = cond_.rows_used();
    lb_.segment(nU, na - nU).setZero();
    ub_.segment(nU, na - nU).setConstant(kInf);
    return factored ? qp_.solve_factored(g_.head(na), lb_.head(na), ub_.head(na), cl_.head(mu), cu_.head(mu))
                    : qp_.solve(g_.head(na), lb_.head(na), ub_.head(na), cl_.head(mu), cu_.head(mu));
  }

  /// The stage-wise path's fallback (RtiSettings::stagewise_fallback): this linearisation
  /// condensed now, O(N^2), into the storage kept for it, and its QP solved by DenseQp, which
  /// then answers for the step; the stage-wise QP starts cold next time.
  QpStatus solve_condensed_fallback(const State& dx0) {
    cond_.form_factor = true;
    cond_.form_rows = true;
    cond_.form_initial_state_part = !to_convergence_;
    cond_.condense(u_);
    QpStatus qs = load_dense();
    if (qs == QpStatus::solved) qs = solve_dense(dx0);
    cond_.form_factor = false;
    cond_.form_rows = false;
    cond_.form_initial_state_part = false;
    dense_fallback_used_ = true;
    ++sum_.condensed_fallbacks;
    sw_qp_.reset();
    return qs;
  }

  QpStatus solve_qp(const State& dx0) {
    if (matrix_status_ != QpStatus::solved) {
      sum_.qp_status = matrix_status_;
      return matrix_status_;
    }
    const int nU = cond_.num_inputs();
    for (int k = 0; k < N_; ++k) {
      Input lb, ub;
      ocp_.input_bounds(k, lb, ub);
      lb_.template segment<nu>(nu * k) = lb - u_[k];
      ub_.template segment<nu>(nu * k) = ub - u_[k];
    }
    QpStatus qs = QpStatus::invalid_input;
    dense_fallback_used_ = false;
    if (stagewise_) {
      qs = sw_qp_.solve(cond_, dx0, lb_.head(nU), ub_.head(nU));
      if (!sw_qp_.certified() && qs != QpStatus::invalid_input && qs != QpStatus::not_convex) {
        if (s_.stagewise_fallback)
          qs = solve_condensed_fallback(dx0);
        else if (qs == QpStatus::solved)
          qs = QpStatus::max_iterations;  // not certain: no step is taken on it
      }
    } else {
      qs = solve_dense(dx0);
    }
    if (forced_qp_failures_ > 0) {  // solvers/fault_injection.hpp
      --forced_qp_failures_;
      if (qs == QpStatus::solved) qs = QpStatus::max_iterations;
    }
    const DenseQpResults& r = qp_results();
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

  /// x += alpha dx, u += alpha du, s += alpha (s_qp - s), with dx expanded (Condenser::expand).
  void apply_step(double alpha) {
    for (int k = 0; k <= N_; ++k) x_[k] += alpha * dx_[k];
    for (int k = 0; k < N_; ++k) u_[k] += alpha * z_.template segment<nu>(nu * k);
    sl_ += alpha * (z_.template tail<ns>() - sl_);
  }

  /// The last QP's multipliers in the full layout (kkt_); returns |lambda|_inf.
  double store_multipliers() { return kkt_.store_multipliers(cond_, qp_results(), dx_, z_); }
  /// KKT figures at the current linearisation (kkt.hpp); `condensed`: its QP is condensed
  /// (never on the stage-wise path, whose stationarity takes the adjoint recursion).
  void kkt_at_linearization(KktFigures& out, bool condensed = true) {
    kkt_.figures(ocp_, cond_, qp_results(), sl_, condensed && !stagewise_, out);
  }

  /// The failure policy's first stage (PlanFallback): the inputs just solved for, u + du
  /// while the QP's step is still to be applied (the RTI's, until the next prepare()).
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
    reset_qp();
  }

  /// The failure policy's second stage (NlpFallback): Ipopt on the full NLP from the current
  /// trajectory, within the step's budget (`spent_us` of it used before t0, e.g. by
  /// prepare()). On success its solution becomes the trajectory (the next RTI continues from it).
  bool fallback_solve(const State& x0, Clock::time_point t0, double spent_us = 0.0) {
    if (!nlp_fallback_.solve(ocp_, x0, x_, u_, sl_, xt_, ut_, s_.time_budget_us, spent_us, t0)) return false;
    reset_qp();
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
  bool stagewise_;  // the QPs are StagewiseQp's (RtiSettings::stagewise_qp), else DenseQp's
  bool to_convergence_;  // SqpSolver's (dx0 = 0 in every QP)
  bool dense_fallback_used_ = false;  // the last QP was the stage-wise path's condensed fallback
  Cond cond_;
  DenseQp qp_;
  StagewiseQp<Cond> sw_qp_;
  QpStatus matrix_status_ = QpStatus::invalid_input;
  std::vector<State> x_, xt_, dx_;
  std::vector<Input> u_, ut_;
  Slacks sl_;
  State dx0_ = State::Zero();
  Eigen::VectorXd g_, lb_, ub_, cl_, cu_, z_;  // z_: full layout (every slack)
  Summary sum_{};
  PlanFallback<nu> plans_;          // the failure policy's last good plan
  NlpFallback<OcpT> nlp_fallback_;  // and its optional Ipopt stage
  // The exact Hessian (SqpSolver): on for its linearisations; the multipliers it uses; the
  // Gauss-Newton models to fall back on.
  bool exact_hessian_ = false;
  bool curvature_added_ = false;
  KktRecovery<OcpT, Cond> kkt_;  // multipliers and KKT figures
  std::vector<typename OcpT::Quadratic> gn_;
  typename OcpT::CurvatureWorkspace cws_;
  bool initialized_ = false;
  bool prepared_ = false;      // RtiSolver: linearised and condensed for the next feedback()
  bool step_pending_ = false;  // RtiSolver: the last feedback's QP step is still to be applied
  int forced_qp_failures_ = 0;  // solvers/fault_injection.hpp
  std::string_view name_;       // the solver's class, in its error messages
};

// Out of class, so that `extern template class ShootingSolver<...>` (solvers/paper_rti_solver.hpp)
// keeps the translation units that include it from instantiating the solver again.
template <class OcpT>
ShootingSolver<OcpT>::ShootingSolver(OcpT ocp, const RtiSettings& settings, std::string_view name,
                                     bool to_convergence)
    : ocp_(std::move(ocp)), s_(validated(settings)), N_(ocp_.horizon()),
      stagewise_(s_.stagewise_qp(N_, to_convergence)), to_convergence_(to_convergence), cond_(N_),
      qp_(stagewise_ && !s_.stagewise_fallback ? 1 : cond_.num_variables(),
          stagewise_ && !s_.stagewise_fallback ? 0 : cond_.num_rows(), s_.qp),
      name_(name) {
  x_.assign(N_ + 1, State::Zero());
  u_.assign(N_, ocp_.hover());
  dx_.assign(N_ + 1, State::Zero());
  xt_ = x_;
  ut_ = u_;
  plans_ = PlanFallback<nu>(N_, ocp_.dt());
  gn_.resize(N_ + 1);
  cws_ = ocp_.curvature_workspace();
  cond_.form_hessian = !stagewise_ && s_.qp_factorization == QpFactorization::dense;
  cond_.form_factor = !stagewise_ && s_.qp_factorization == QpFactorization::riccati;
  cond_.form_stagewise = stagewise_;
  if (stagewise_ && s_.stagewise_fallback) cond_.form_factor = true;  // its storage, for the fallback
  cond_.fit_storage();  // only the matrices the QP takes (H or its factor U, C) are kept
  if (stagewise_) {
    // The stage-wise path: the recursion stage by stage and the row layout, nothing condensed
    // (dx0 enters the stage-wise QP directly). The fallback's storage stays sized.
    cond_.form_factor = false;
    cond_.form_rows = false;
    cond_.form_initial_state_part = false;
    sw_qp_ = StagewiseQp<Cond>(cond_, s_.qp);
  }
  const int n = cond_.num_variables(), m = cond_.num_rows();
  g_.setZero(n);
  lb_.setZero(n);
  ub_.setZero(n);
  cl_.setZero(m);
  cu_.setZero(m);
  z_.setZero(n);
  kkt_ = KktRecovery<OcpT, Cond>(N_, n);
  sl_.setZero();
  if (s_.ipopt_fallback) nlp_fallback_ = NlpFallback<OcpT>(ocp_, s_.ipopt_fallback_budget_s);
}

template <class OcpT>
void ShootingSolver<OcpT>::reset(const State& x0) {
  if (!x0.allFinite()) check::finite(fmt::format("{}.reset.x0", name_), x0);
  restart_from_hover(x0);
  plans_.forget();
}

template <class OcpT>
void ShootingSolver<OcpT>::set_initial_guess(std::span<const State> xs, std::span<const Input> us) {
  if (static_cast<int>(xs.size()) != N_ + 1)
    throw InvalidArgument(fmt::format("{}.initial_guess.states", name_), fmt::format("{} states", xs.size()),
                          fmt::format("must be N + 1 = {}", N_ + 1));
  if (static_cast<int>(us.size()) != N_)
    throw InvalidArgument(fmt::format("{}.initial_guess.inputs", name_), fmt::format("{} inputs", us.size()),
                          fmt::format("must be N = {}", N_));
  for (std::size_t k = 0; k < xs.size(); ++k)
    if (!xs[k].allFinite()) check::finite(fmt::format("{}.initial_guess.states[{}]", name_, k), xs[k]);
  for (std::size_t k = 0; k < us.size(); ++k)
    if (!us[k].allFinite()) check::finite(fmt::format("{}.initial_guess.inputs[{}]", name_, k), us[k]);
  std::copy(xs.begin(), xs.end(), x_.begin());
  std::copy(us.begin(), us.end(), u_.begin());
  start_from_trajectory();
  plans_.forget();
}

template <class OcpT>
double ShootingSolver<OcpT>::objective() const {
  return objective_of(x_, u_, sl_);
}

}  // namespace sightline
