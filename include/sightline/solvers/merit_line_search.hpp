#pragma once
// Globalisation of the SQP (docs/solver.md, "Globalisation"): the L1 merit function
//   phi(w) = f(w) + nu |c(w)|_1
// (c: the shooting defects and the path rows' violations beyond their slacks), its penalty
// rule, and the non-monotone Armijo test of the backtracking line search. The solver evaluates
// f and |c|_1 at the trial points; this class decides.
//  - Penalty: the QP step is a descent direction of phi when nu exceeds the QP's largest
//    multiplier |y|_inf (with a positive definite Hessian). Each step sets nu to the larger of
//    need = margin |y|_inf + 1 and the mean of the last nu and need: it follows the multipliers
//    down again as they settle (Powell's rule), instead of keeping the first QP's, typically
//    far larger, value for the whole solve.
//  - Acceptance: phi(alpha) <= max over the last `memory` iterates' phi (re-evaluated with
//    today's nu) + armijo alpha min(D, 0), D = grad f' step - nu |c|_1 (Grippo, Lampariello
//    and Lucidi's non-monotone rule; memory 1 is the classic monotone test). Near a solution
//    the full step of a Newton-type SQP can raise phi for one iteration (the Maratos effect):
//    the memory lets it through, where the monotone test keeps cutting it to tiny steps.

#include <algorithm>
#include <array>
#include <cmath>
#include <string_view>

#include <fmt/format.h>

#include "sightline/core/error.hpp"

namespace sightline {

struct LineSearchSettings {
  static constexpr int max_memory = 8;

  bool enabled = true;       ///< backtracking on the merit function; false: full steps
  double armijo = 1e-4;      ///< sufficient-decrease constant [-], in [0, 0.5]
  double backtrack = 0.5;    ///< step reduction per backtrack [-], in (0, 1)
  int max_backtracks = 30;   ///< backtracks before the step is taken anyway [-]
  int memory = 4;            ///< iterates the non-monotone test looks back over, 1..max_memory (1: monotone) [-]
  double penalty_margin = 1.2;  ///< nu >= penalty_margin |y|_inf + 1 [-], >= 1

  /// Throws InvalidArgument naming the field (prefix.armijo, ...).
  void validate(std::string_view prefix = "LineSearchSettings") const {
    check::in_range(fmt::format("{}.armijo", prefix), armijo, 0.0, 0.5);
    if (!(backtrack > 0.0 && backtrack < 1.0))
      throw InvalidArgument(fmt::format("{}.backtrack", prefix), fmt::format("{}", backtrack), "must lie in (0, 1)");
    if (max_backtracks < 0)
      throw InvalidArgument(fmt::format("{}.max_backtracks", prefix), fmt::format("{}", max_backtracks),
                            "must be >= 0");
    if (memory < 1 || memory > max_memory)
      throw InvalidArgument(fmt::format("{}.memory", prefix), fmt::format("{}", memory),
                            fmt::format("must lie in [1, {}]", max_memory));
    if (!(penalty_margin >= 1.0) || !std::isfinite(penalty_margin))
      throw InvalidArgument(fmt::format("{}.penalty_margin", prefix), fmt::format("{}", penalty_margin),
                            "must be finite and >= 1");
  }
};

/// The merit function's state over one solve: the penalty and the last iterates' f and |c|_1.
/// Allocation-free.
class L1MeritLineSearch {
 public:
  explicit L1MeritLineSearch(const LineSearchSettings& s = {}) : s_(s) {}

  [[nodiscard]] const LineSearchSettings& settings() const noexcept { return s_; }
  [[nodiscard]] double penalty() const noexcept { return nu_; }

  /// A new solve: penalty 1, no history.
  void start() noexcept {
    nu_ = 1.0;
    count_ = 0;
  }

  /// One step from the current iterate (objective f0, infeasibility c0 = |c|_1, and
  /// df = grad f' step): updates the penalty from the QP's largest multiplier magnitude ymax,
  /// records the iterate, and fixes the reference of accepts().
  void begin_step(double f0, double c0, double df, double ymax) noexcept {
    const double need = s_.penalty_margin * ymax + 1.0;
    nu_ = std::max(need, 0.5 * (nu_ + need));
    hist_[static_cast<std::size_t>(count_ % LineSearchSettings::max_memory)] = {f0, c0};
    ++count_;
    phi0_ = f0 + nu_ * c0;
    D_ = df - nu_ * c0;
    ref_ = phi0_;
    const int n = std::min(count_, s_.memory);
    for (int j = 1; j < n; ++j) {
      const auto& h = hist_[static_cast<std::size_t>((count_ - 1 - j) % LineSearchSettings::max_memory)];
      ref_ = std::max(ref_, h[0] + nu_ * h[1]);
    }
  }

  /// phi at the current iterate and the directional derivative D along the step, from the last
  /// begin_step().
  [[nodiscard]] double merit() const noexcept { return phi0_; }
  [[nodiscard]] double directional_derivative() const noexcept { return D_; }

  /// Whether the trial point alpha along the step, with objective f and infeasibility c, is
  /// accepted. A slack of 1e-12 (1 + |phi0|) keeps round-off from rejecting the tiny steps near
  /// convergence.
  [[nodiscard]] bool accepts(double f, double c, double alpha) const noexcept {
    const double phi = f + nu_ * c;
    const double noise = 1e-12 * (1.0 + std::abs(phi0_));
    return std::isfinite(phi) && phi <= ref_ + s_.armijo * alpha * std::min(D_, 0.0) + noise;
  }

 private:
  LineSearchSettings s_;
  double nu_ = 1.0, phi0_ = 0.0, D_ = 0.0, ref_ = 0.0;
  std::array<std::array<double, 2>, LineSearchSettings::max_memory> hist_{};
  int count_ = 0;
};

}  // namespace sightline
