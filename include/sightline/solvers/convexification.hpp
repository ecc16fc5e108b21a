#pragma once
// Convexification of an indefinite SQP Hessian (docs/solver.md, "Convexification"): what
// SqpSolver::solve() does when the exact condensed Hessian is not positive definite. The QP
// solver needs a positive definite Hessian. The exact one is often indefinite even at the
// solution, along directions the active constraints make irrelevant: inputs held at a bound
// (a saturated yaw rate), an obstacle's active distance row. The active-set convexification
// adds curvature along exactly those directions, where a step that keeps the active set is
// zero, so the QP's step and multipliers stay those of the exact Hessian's QP on that active
// set. Where the Hessian is indefinite on the free directions too, the point is far from any
// minimum (the reduced Hessian of a minimum is positive semidefinite), and the Gauss-Newton
// Hessian gives the better step there.

#include <string_view>

#include <fmt/format.h>

#include "sightline/core/error.hpp"

namespace sightline {

/// What solve() does with an exact condensed Hessian that is not positive definite.
enum class Convexification {
  /// By the last QP's active set (ConvexificationSettings; default):
  ///  1. every path row the last QP held active (non-zero multiplier) adds
  ///     row_weight * max(1, |Q_k|_max) / |J_r|^2 * J_r' J_r to its node's state block Q_k;
  ///  2. in the backward Riccati recursion, the inputs the last QP held at a bound get the
  ///     diagonal shift in R_k that leaves their Schur complement at bound_shift times the
  ///     stage's scale, so that the recursion nearly eliminates the free inputs alone
  ///     (Condenser::convexify_inputs).
  /// If a stage's free inputs' block is not positive definite (pivots below pivot_floor times
  /// the stage's scale), that QP takes the Gauss-Newton Hessian instead.
  active_set,
  /// Every such QP takes the Gauss-Newton Hessian.
  gauss_newton,
};

[[nodiscard]] constexpr std::string_view to_string(Convexification c) noexcept {
  switch (c) {
    case Convexification::active_set: return "active_set";
    case Convexification::gauss_newton: return "gauss_newton";
  }
  return "unknown";
}

struct ConvexificationSettings {
  Convexification method = Convexification::active_set;
  double row_weight = 1.0;         ///< active rows' J'J weight, relative to max(1, |Q_k|) [-]
  double bound_shift = 10.0;       ///< bound inputs' Schur complement, relative to the stage's scale [-]
  double pivot_floor = 1e-8;       ///< smallest Cholesky pivot of a free block, relative to its stage's scale [-], in (0, 1)

  /// Throws InvalidArgument naming the field (prefix.method, ...).
  void validate(std::string_view prefix = "ConvexificationSettings") const {
    if (method != Convexification::active_set && method != Convexification::gauss_newton)
      throw InvalidArgument(fmt::format("{}.method", prefix), fmt::format("{}", static_cast<int>(method)),
                            "must be active_set or gauss_newton");
    check::positive(fmt::format("{}.row_weight", prefix), row_weight);
    check::positive(fmt::format("{}.bound_shift", prefix), bound_shift);
    if (!(pivot_floor > 0.0 && pivot_floor < 1.0))
      throw InvalidArgument(fmt::format("{}.pivot_floor", prefix), fmt::format("{}", pivot_floor),
                            "must lie in (0, 1)");
  }
};

}  // namespace sightline
