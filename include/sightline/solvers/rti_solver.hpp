#pragma once
// sightline::RtiSolver: the real-time iteration on the multiple-shooting OCP (Gauss-Newton,
// full condensing onto the inputs, the dense active-set QP: solvers/shooting_solver.hpp).
//  - prepare() linearises and condenses around the current trajectory (everything that does
//    not need the new state); feedback(x0) solves the condensed QP for the measured state and
//    returns u_0. One feedback + one prepare per control step.
//  - Warm start: the trajectory is shifted by the control period between steps (one node when
//    the control period equals dt) and the QP starts from the previous active set.
//  - Failure policy (docs/solver.md; its stages in solvers/failure_policy.hpp): the QP's
//    solution if it solved; else, when enabled, Ipopt on the full NLP within a CPU-time budget
//    (NlpFallback); else the last good plan advanced in time (PlanFallback); else hover. The
//    command is always finite and inside the input bounds.
// SQP to convergence on the same problem is SqpSolver (solvers/sqp_solver.hpp).

#include "sightline/solvers/shooting_solver.hpp"

namespace sightline {

template <class OcpT>
class RtiSolver : public ShootingSolver<OcpT> {
  using Base = ShootingSolver<OcpT>;

 public:
  using typename Base::Input;
  using typename Base::State;
  using typename Base::Summary;

  explicit RtiSolver(OcpT ocp, const RtiSettings& settings = {}) : Base(std::move(ocp), settings, "RtiSolver", false) {}

  /// Preparation phase: applies the last feedback's step, shifts by the control period,
  /// linearises and condenses. Does nothing before the first reset()/feedback().
  /// Changes to the problem (obstacles, target, references, weights, bounds) take effect at
  /// the next prepare(); calling it again before feedback() re-linearises with them, without
  /// shifting the trajectory a second time.
  void prepare();

  /// Feedback phase: the QP for the measured state x0, and u_0. Never throws on bad data:
  /// a non-finite x0 gives invalid_input and a fallback command.
  const Summary& feedback(const State& x0);

 private:
  using Clock = typename Base::Clock;
  using Base::nu;
  using Base::ns;
  using Base::apply_step;
  using Base::clamp_input;
  using Base::condense;
  using Base::cond_;
  using Base::dx0_;
  using Base::dx_;
  using Base::fall_back;
  using Base::fallback_solve;
  using Base::initialized_;
  using Base::kkt_at_linearization;
  using Base::linearize;
  using Base::max_slack;
  using Base::N_;
  using Base::ocp_;
  using Base::plans_;
  using Base::prepared_;
  using Base::record_plan;
  using Base::recover_after_failure;
  using Base::reset_summary;
  using Base::s_;
  using Base::solve_qp;
  using Base::step_pending_;
  using Base::sum_;
  using Base::u_;
  using Base::ut_;
  using Base::valid_state;
  using Base::x_;
  using Base::xt_;
  using Base::z_;
  using Base::us_between;
  using Base::us_since;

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

  KktFigures prep_kkt_{};  // prepare()'s KKT figures, reported by the next feedback()
};

template <class OcpT>
void RtiSolver<OcpT>::prepare() {
  const auto t0 = Clock::now();
  if (!initialized_) return;
  SolverTimings& tm = sum_.timing;
  tm = SolverTimings{};
  // One clock reading per phase boundary (linearize()): the step and the shift are expand_us.
  if (step_pending_) {
    cond_.expand(dx0_, z_, dx_);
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
  if (!initialized_) this->reset(x0);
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

}  // namespace sightline
