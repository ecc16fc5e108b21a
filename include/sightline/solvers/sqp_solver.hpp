#pragma once
// sightline::SqpSolver: SQP to convergence on the multiple-shooting OCP (the linearisation,
// condensing and QP of solvers/shooting_solver.hpp): solve(x0) iterates from the current
// trajectory (or hover at x0 if there is none) until it is feasible and stationary to the
// tolerance, with the exact Hessian by default (the first QP of a call Gauss-Newton), an
// L1-merit line search (solvers/merit_line_search.hpp), an iteration cap and a wall-clock
// budget. Without its own solution (a QP that fails, or a budget spent before the first QP)
// the step takes the failure policy's command, as the RTI does. The real-time iteration on
// the same problem is RtiSolver (solvers/rti_solver.hpp); set_initial_guess() carries a
// trajectory from one to the other.

#include "sightline/solvers/shooting_solver.hpp"

namespace sightline {

template <class OcpT>
class SqpSolver : public ShootingSolver<OcpT> {
  using Base = ShootingSolver<OcpT>;

 public:
  using typename Base::Input;
  using typename Base::Slacks;
  using typename Base::State;
  using typename Base::Summary;

  explicit SqpSolver(OcpT ocp, const RtiSettings& settings = {})
      : Base(std::move(ocp), settings, "SqpSolver", true), merit_(this->s_.line_search) {
    // x_0 is fixed in every QP of solve() (dx0 = 0): no condensation needs the initial state's part.
    this->cond_.form_initial_state_part = false;
  }

  /// SQP from the current trajectory (or hover at x0 if none) to convergence, the iteration
  /// cap or the time budget.
  const Summary& solve(const State& x0);

 private:
  using Clock = typename Base::Clock;
  using Base::nu;
  using Base::ns;
  using Base::apply_step;
  using Base::clamp_input;
  using Base::condense;
  using Base::cond_;
  using Base::dx_;
  using Base::exact_hessian_;
  using Base::fall_back;
  using Base::fallback_solve;
  using Base::initialized_;
  using Base::kkt_;
  using Base::kkt_at_linearization;
  using Base::linearize;
  using Base::max_slack;
  using Base::N_;
  using Base::objective_of;
  using Base::ocp_;
  using Base::record_plan;
  using Base::recover_after_failure;
  using Base::reset_summary;
  using Base::s_;
  using Base::sl_;
  using Base::solve_qp;
  using Base::store_multipliers;
  using Base::sum_;
  using Base::u_;
  using Base::ut_;
  using Base::valid_state;
  using Base::x_;
  using Base::xt_;
  using Base::z_;
  using Base::us_since;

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
    const DenseQpResults& r = this->qp_results();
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

  L1MeritLineSearch merit_;  // the globalisation
};

template <class OcpT>
auto SqpSolver<OcpT>::solve(const State& x0) -> const Summary& {
  const auto t0 = Clock::now();
  reset_summary();
  sum_.timing = SolverTimings{};
  if (!valid_state(x0)) {
    sum_.status = SolverStatus::invalid_input;
    fall_back();
    return sum_;
  }
  if (!initialized_) this->reset(x0);
  x_[0] = x0;
  merit_.start();
  sum_.status = SolverStatus::max_iterations;
  // The exact Hessian needs multipliers: the first QP of a call has none and is Gauss-Newton.
  exact_hessian_ = false;
  const State zero = State::Zero();
  bool have_multipliers = false;
  bool linearized = false;  // by the line search, at its accepted full step
  for (int it = 0;; ++it) {
    if (!linearized) linearize(sum_.timing);
    // Converged when the new point is feasible and stationary with the last multipliers. The
    // test needs no condensation (stationarity_before_condensing), so the last linearisation,
    // and one that max_iterations or the time budget ends at, is never condensed.
    if (have_multipliers && infeasibility_at_linearization() <= s_.tolerance) {
      const auto tc = Clock::now();
      const double stat = kkt_.stationarity_before_condensing(cond_, this->qp_results(), sl_);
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
    cond_.expand(zero, z_, dx_);  // x_0 is fixed: dx0 = 0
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

}  // namespace sightline
