#pragma once
// The contract every path constraint meets. A path constraint is a term like a cost: a family
// of rows lower <= g(x_k) <= upper at the nodes k = 1..N, each hard or softened by a slack
// s >= 0 with the penalty rho1 s + rho2 s^2. Ocp concatenates the rows of its constraint terms
// in their order, and their slacks likewise; capacities are known at compile time, the rows
// and slacks in use are chosen at run time (docs/math.md, "Constraints").

#include <algorithm>
#include <array>
#include <cmath>
#include <concepts>
#include <limits>
#include <span>
#include <string_view>

#include <fmt/format.h>

#include "sightline/core/environment.hpp"
#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"

namespace sightline {

/// How a constraint family enters the problem.
enum class ConstraintMode {
  off,   ///< not imposed
  hard,  ///< imposed exactly (the QP may be infeasible)
  soft,  ///< imposed with a slack s >= 0 penalised by rho1 s + rho2 s^2 (always feasible)
};

[[nodiscard]] constexpr std::string_view to_string(ConstraintMode m) noexcept {
  switch (m) {
    case ConstraintMode::off: return "off";
    case ConstraintMode::hard: return "hard";
    case ConstraintMode::soft: return "soft";
  }
  return "unknown";
}

/// Penalty on one slack: exact (L1) rho1 s plus quadratic rho2 s^2.
struct SlackPenalty {
  double l1 = 1e3;  ///< rho1 [cost per unit of slack]; exact when above the constraint's multiplier
  double l2 = 1e2;  ///< rho2 [cost per unit of slack^2]; > 0 keeps the QP strictly convex

  void validate(std::string_view field) const {
    if (std::isfinite(l1) && l1 >= 0.0 && std::isfinite(l2) && l2 > 0.0) return;  // no formatting when valid
    check::non_negative(fmt::format("{}.l1", field), l1);
    check::positive(fmt::format("{}.l2", field), l2);
  }
};

/// The linearised path rows of one node, lower <= g + J dx (+- slack) <= upper, with room for
/// NR rows (the sum of the problem's constraint terms' max_rows).
template <int NX, int NR>
struct PathRows {
  static constexpr int capacity = NR;
  int count = 0;
  bool overflowed = false;  ///< a term appended beyond the capacity (see add)
  std::array<double, NR> g{}, lower{}, upper{};
  std::array<int, NR> slack{};  ///< slack index in the problem, -1 for hard rows
  Matrix<NR, NX> J;

  /// No rows.
  void clear() noexcept {
    count = 0;
    overflowed = false;
  }

  /// Appends a row (the term fills J.row(index) when the Jacobian is asked for); returns its index.
  /// A term that appends more rows than declared (its max_rows) gets the last row again, made
  /// NaN, and `overflowed` is set: every write stays inside the arrays, and the node's rows are
  /// non-finite, so the QP reports invalid_input and the failure policy answers.
  int add(double value, double lo, double up, int slack_index) noexcept {
    static_assert(NR >= 1, "PathRows::add needs room for a row");
    int r = count;
    if (r < NR) {
      ++count;
    } else {
      overflowed = true;
      r = NR - 1;
      value = std::numeric_limits<double>::quiet_NaN();
    }
    g[static_cast<std::size_t>(r)] = value;
    lower[static_cast<std::size_t>(r)] = lo;
    upper[static_cast<std::size_t>(r)] = up;
    slack[static_cast<std::size_t>(r)] = slack_index;
    return r;
  }
};

namespace detail {
/// The rows type a constraint term is checked against: its own capacity.
template <class T, class M>
using OwnRows = PathRows<M::nx, T::max_rows>;
}  // namespace detail

/// A path constraint on model M:
///  - `max_rows`, `max_slacks`: compile-time capacities of its rows and slacks at one node;
///    `max_two_sided_rows`: how many of its rows can have both bounds finite (a soft two-sided
///    row takes two rows of the condensed QP);
///  - `name()`;
///  - `append_rows(ctx, [env,] x, rows, slack_offset, jacobian)`: appends its rows at node ctx
///    to `rows` (PathRows::add, and J.row when `jacobian`), at most max_rows, none when off;
///    a soft row's slack index is slack_offset plus the term's own index (< max_slacks);
///  - `slacks_in_use([env])`: how many of its slacks are in use (the first ones; the others are
///    fixed at zero), and `slack_penalty()`: their penalty.
/// Optionally `add_row_curvature(ctx, [env,] x, y, H)`: adds sum_r y_r d^2 g_r / dx^2 over the
/// rows it can in closed form to the x block of H (over (x, u)) and sets those y_r to zero;
/// Ocp differences the Jacobian for the rest. `env` is passed to terms that declare it (the
/// shared scene: the target and the obstacles); a term that does not need it leaves it out.
template <class T, class M>
concept PathConstraint =
    requires {
      { T::max_rows } -> std::convertible_to<int>;
      { T::max_slacks } -> std::convertible_to<int>;
      { T::max_two_sided_rows } -> std::convertible_to<int>;
    } && (T::max_rows >= 0) && (T::max_slacks >= 0) && (T::max_two_sided_rows >= 0) &&
    (T::max_two_sided_rows <= T::max_rows) &&
    requires(const T& t, const NodeContext& c, const Environment& e, const typename M::State& x,
             detail::OwnRows<T, M>& rows) {
      { t.name() } -> std::convertible_to<std::string_view>;
      { t.slack_penalty() } -> std::convertible_to<const SlackPenalty&>;
      requires requires { t.append_rows(c, e, x, rows, 0, true); } || requires { t.append_rows(c, x, rows, 0, true); };
      requires requires {
        { t.slacks_in_use(e) } -> std::convertible_to<int>;
      } || requires {
        { t.slacks_in_use() } -> std::convertible_to<int>;
      };
    };

namespace detail {
// Calls with the shared environment for the terms that declare it, without for the others.
template <class T, class State, class Rows>
void append_rows(const T& t, const NodeContext& c, const Environment& env, const State& x, Rows& rows, int offset,
                 bool jacobian) {
  if constexpr (requires { t.append_rows(c, env, x, rows, offset, jacobian); })
    t.append_rows(c, env, x, rows, offset, jacobian);
  else
    t.append_rows(c, x, rows, offset, jacobian);
}
template <class T>
int slacks_in_use(const T& t, const Environment& env) {
  if constexpr (requires { t.slacks_in_use(env); }) return t.slacks_in_use(env);
  else return t.slacks_in_use();
}
template <class T, class State, class Hessian>
void add_row_curvature(const T& t, const NodeContext& c, const Environment& env, const State& x, std::span<double> y,
                       Hessian& H) {
  if constexpr (requires { t.add_row_curvature(c, env, x, y, H); }) t.add_row_curvature(c, env, x, y, H);
  else if constexpr (requires { t.add_row_curvature(c, x, y, H); }) t.add_row_curvature(c, x, y, H);
}
}  // namespace detail

}  // namespace sightline
