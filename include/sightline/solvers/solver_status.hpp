#pragma once
// One status enum and one result struct per solve (STYLE practice 4).

#include <string_view>

namespace sightline {

enum class SolverStatus {
  solved,          ///< converged to the tolerance (solve) or the QP was solved (RTI feedback)
  max_iterations,  ///< SQP iteration cap reached; the best iterate is kept
  time_budget,     ///< wall-clock budget reached; the best iterate is kept
  qp_failed,       ///< the QP could not be solved (iteration cap, not convex, numerical trouble)
  infeasible,      ///< the QP is infeasible (hard constraints that cannot hold)
  invalid_input,   ///< a non-finite or out-of-range input (state, bounds); nothing was changed
};

[[nodiscard]] constexpr std::string_view to_string(SolverStatus s) noexcept {
  switch (s) {
    case SolverStatus::solved: return "solved";
    case SolverStatus::max_iterations: return "max_iterations";
    case SolverStatus::time_budget: return "time_budget";
    case SolverStatus::qp_failed: return "qp_failed";
    case SolverStatus::infeasible: return "infeasible";
    case SolverStatus::invalid_input: return "invalid_input";
  }
  return "unknown";
}

/// Where the returned command came from (the failure policy, docs/solver.md).
enum class CommandSource {
  optimal,        ///< this step's QP (or SQP) solution
  previous_plan,  ///< the last good plan, advanced by the time elapsed since it was computed
  fallback_solver,///< the fallback NLP solver (Ipopt)
  hover,          ///< the model's hover input clamped to the bounds: the last resort
};

[[nodiscard]] constexpr std::string_view to_string(CommandSource s) noexcept {
  switch (s) {
    case CommandSource::optimal: return "optimal";
    case CommandSource::previous_plan: return "previous_plan";
    case CommandSource::fallback_solver: return "fallback_solver";
    case CommandSource::hover: return "hover";
  }
  return "unknown";
}

/// Timings of one call, in microseconds.
struct SolverTimings {
  double linearize_us = 0.0;  ///< integration with sensitivities, cost and constraint models
  double condense_us = 0.0;   ///< dense QP construction and its factorisation; solve(): and its convergence test
  double qp_us = 0.0;         ///< QP solve(s)
  double expand_us = 0.0;     ///< state expansion, step, line search; prepare(): the step and the shift
  double total_us = 0.0;      ///< the whole call
};

}  // namespace sightline
