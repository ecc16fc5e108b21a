#pragma once
// The failure policy's stages as parts a solver holds (docs/solver.md, docs/reliability.md):
// when a step's QP fails, the command comes from
//  1. NlpFallback: Ipopt on the full NLP from the current trajectory, within a CPU-time budget
//     and the step's wall-clock budget (optional: RtiSettings::ipopt_fallback);
//  2. PlanFallback: the last good plan, played on at its age;
//  3. hover (PlanFallback answers nothing).
// ShootingSolver (for RtiSolver and SqpSolver alike) runs them in this order; each stage is
// sized and calibrated at construction, so a failed step allocates nothing beyond what Ipopt
// itself does.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <exception>
#include <memory>
#include <optional>
#include <vector>

#include "sightline/config.hpp"
#include "sightline/core/types.hpp"
#if SIGHTLINE_HAS_IPOPT
#include "sightline/solvers/ipopt_solver.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#endif

namespace sightline {

namespace detail {
struct FaultInjection;  // solvers/fault_injection.hpp
}  // namespace detail

/// The last good plan (the inputs of the last solved step), and how long ago it was made.
template <int NU>
class PlanFallback {
 public:
  using Input = Vector<NU>;

  PlanFallback() = default;
  /// A plan of `horizon` inputs, `node_dt` apart [s].
  PlanFallback(int horizon, double node_dt) : plan_(static_cast<std::size_t>(horizon), Input::Zero()), dt_(node_dt) {}

  /// No plan (a new trajectory: the old plan is not its plan).
  void forget() noexcept { valid_ = false; }
  /// A good step: input_at(k) for k < horizon becomes the plan, of age 0. Allocation-free.
  template <class InputAt>
  void record(InputAt&& input_at) {
    for (std::size_t k = 0; k < plan_.size(); ++k) plan_[k] = input_at(static_cast<int>(k));
    valid_ = !plan_.empty() && plan_[0].allFinite();
    age_ = 0.0;
  }
  /// Time passes [s].
  void age_by(double seconds) noexcept { age_ += seconds; }

  /// The plan's input at its age (linear between nodes), or nothing when there is no plan,
  /// it is used up or the input is not finite: then the command is hover.
  [[nodiscard]] std::optional<Input> input() const {
    const double pos = age_ / dt_;
    const int n = static_cast<int>(plan_.size());
    if (!valid_ || !(pos < n)) return std::nullopt;
    const int k = static_cast<int>(pos);
    const double f = pos - k;
    const Input u = k + 1 < n ? Input((1.0 - f) * plan_[static_cast<std::size_t>(k)] +
                                      f * plan_[static_cast<std::size_t>(k + 1)])
                              : plan_[static_cast<std::size_t>(k)];
    if (!u.allFinite()) return std::nullopt;
    return u;
  }
  [[nodiscard]] bool valid() const noexcept { return valid_; }

 private:
  std::vector<Input> plan_;
  double dt_ = 1.0;
  double age_ = 0.0;
  bool valid_ = false;
};

/// Ipopt on the full NLP of an OCP, as the failure policy's second stage. Off when
/// default-constructed (or without Ipopt); on, it times two short solves at construction so
/// that the budget check has a measured set-up and iteration time from the first fallback on.
template <class OcpT>
class NlpFallback {
 public:
  using State = typename OcpT::State;
  using Input = typename OcpT::Input;
  using Slacks = typename OcpT::Slacks;
  using Clock = std::chrono::steady_clock;

  NlpFallback() = default;
  /// On, with `cpu_budget_s` of CPU time per solve (IpoptSettings::max_cpu_time_s).
  NlpFallback(const OcpT& ocp, double cpu_budget_s) {
#if SIGHTLINE_HAS_IPOPT
    IpoptSettings is;
    is.tolerance = 1e-6;
    is.acceptable_tolerance = 1e-4;
    is.max_cpu_time_s = cpu_budget_s;
    ipopt_ = std::make_unique<IpoptSolver>(is);
    calibrate(ocp);
#else
    (void)ocp;
    (void)cpu_budget_s;
#endif
  }

  [[nodiscard]] bool enabled() const noexcept {
#if SIGHTLINE_HAS_IPOPT
    return ipopt_ != nullptr;
#else
    return false;
#endif
  }
  /// [us] What a fallback needs to run under a budget: the longest set-up and two of the
  /// longest iterations measured so far.
  [[nodiscard]] double need_us() const noexcept { return setup_us_ + 2.0 * iteration_us_; }
  /// How many times Ipopt ran (not counting the calibration).
  [[nodiscard]] std::int64_t solves() const noexcept { return solves_; }

  /// Ipopt from the trajectory (x, u) for the measured x0. On success (x, u, sl) hold its
  /// solution (through the scratch trajectories, which keep their sizes) and it returns true.
  /// With a budget (budget_us > 0, of which spent_us went before t0) it runs only if need_us()
  /// fits in what is left, and Ipopt stops where one more iteration would end past it.
  bool solve(const OcpT& ocp, const State& x0, std::vector<State>& x, std::vector<Input>& u, Slacks& sl,
             std::vector<State>& x_scratch, std::vector<Input>& u_scratch, double budget_us, double spent_us,
             Clock::time_point t0) {
#if SIGHTLINE_HAS_IPOPT
    if (!ipopt_) return false;
    if (forced_failures_ > 0) {  // solvers/fault_injection.hpp
      --forced_failures_;
      return false;
    }
    const bool budgeted = budget_us > 0.0;
    if (budgeted && budget_us - spent_us - us_since(t0) < need_us()) return false;
    try {
      const auto tn = Clock::now();
      OcpNlp<OcpT> nlp(ocp, x0, x, u);
      const double nlp_us = us_since(tn);
      const double left_us = budget_us - spent_us - us_since(t0);
      IpoptSettings is = ipopt_->settings();
      is.max_wall_time_s = budgeted ? std::max(1e-6 * left_us, 1e-9) : 0.0;
      is.iteration_time_estimate_s = 1e-6 * iteration_us_;
      ipopt_->set_settings(is);
      ++solves_;
      const IpoptResult r = ipopt_->solve(nlp);
      setup_us_ = std::max(setup_us_, nlp_us + r.setup_time_us);
      iteration_us_ = std::max(iteration_us_, r.longest_iteration_us);
      if (!r.converged() || !r.w.allFinite()) return false;
      nlp.unpack(r.w, x_scratch, u_scratch);
      std::swap(x, x_scratch);
      std::swap(u, u_scratch);
      x_scratch = x;  // keep the scratch trajectories sized
      u_scratch = u;
      sl = r.w.template tail<OcpT::max_slacks>();
    } catch (const std::exception&) {
      return false;  // e.g. bad_alloc: the plan/hover stages still answer
    }
    return true;
#else
    (void)ocp, (void)x0, (void)x, (void)u, (void)sl, (void)x_scratch, (void)u_scratch;
    (void)budget_us, (void)spent_us, (void)t0;
    return false;
#endif
  }

 private:
  friend struct detail::FaultInjection;
  static double us_since(Clock::time_point t0) {
    return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  }
#if SIGHTLINE_HAS_IPOPT
  /// Two short solves from hover at the origin (the first pays one-off costs); later
  /// fallbacks keep the longest times seen.
  void calibrate(const OcpT& ocp) {
    const int n = ocp.horizon();
    std::vector<State> xs(static_cast<std::size_t>(n + 1), State::Zero());
    Input hover = ocp.hover();
    Input lb, ub;
    ocp.input_bounds(0, lb, ub);
    hover = hover.cwiseMax(lb).cwiseMin(ub);
    std::vector<Input> us(static_cast<std::size_t>(n), hover);
    const IpoptSettings is = ipopt_->settings();
    IpoptSettings probe = is;
    probe.max_iterations = 3;
    ipopt_->set_settings(probe);
    for (int pass = 0; pass < 2; ++pass) {
      const auto tn = Clock::now();
      OcpNlp<OcpT> nlp(ocp, xs[0], xs, us);
      const double nlp_us = us_since(tn);
      const IpoptResult r = ipopt_->solve(nlp);
      setup_us_ = nlp_us + r.setup_time_us;
      iteration_us_ = r.longest_iteration_us;
    }
    ipopt_->set_settings(is);
  }
  std::unique_ptr<IpoptSolver> ipopt_;
#endif
  int forced_failures_ = 0;   // solvers/fault_injection.hpp
  double setup_us_ = 0.0;     // [us] longest set-up measured
  double iteration_us_ = 0.0; // [us] longest Ipopt iteration measured
  std::int64_t solves_ = 0;
};

}  // namespace sightline
