#pragma once
// The contract every cost term meets. A term is a weighted residual r(x, u) at a node; its
// contribution to the objective is |r|^2, so the Gauss-Newton Hessian is 2 J'J. Weights are
// folded into r (r = S (y - y_ref) with S'S = W), as Ceres folds them into its residuals.

#include <concepts>
#include <string>
#include <string_view>
#include <utility>

#include "sightline/core/environment.hpp"

namespace sightline {

/// Name and on/off switch shared by the built-in terms.
class TermBase {
 public:
  explicit TermBase(std::string name) : name_(std::move(name)) {}
  [[nodiscard]] std::string_view name() const noexcept { return name_; }
  [[nodiscard]] bool enabled() const noexcept { return enabled_; }
  void set_enabled(bool on) noexcept { enabled_ = on; }

 private:
  std::string name_;
  bool enabled_ = true;
};

/// Gauss-Newton quadratic model of the cost at one node:
/// 1/2 [dx; du]' [Q S'; S R] [dx; du] + [q; r]' [dx; du] + cost.
template <int NX, int NU>
struct NodeQuadratic {
  Matrix<NX, NX> Q;
  Matrix<NU, NX> S;
  Matrix<NU, NU> R;
  Vector<NX> q;
  Vector<NU> r;
  double cost = 0.0;
};

/// A cost term for model M:
///  - `nr`: residual rows (a compile-time capacity; unused rows are zero), with `Residual`,
///    `JacobianX`, `JacobianU` of nr x 1, nr x nx and nr x nu (TermTypes<nr, nx, nu>);
///  - `name()`, `enabled()`: its name and run-time switch (TermBase);
///  - `active_at(ctx)`: whether it contributes at this node (stage nodes, terminal node or both),
///  - `evaluate(ctx, [env,] x, u, r, Jx, Ju)`: the weighted residual, and its Jacobians when the
///    pointers are non-null (at the terminal node u is meaningless and Ju is left zero).
/// `env`, the shared scene (target, obstacles), is passed to the terms that declare it in their
/// signature; a term on its own model's data leaves it out (TrackingCost, AutoDiffCost).
/// Optionally `add_gauss_newton(ctx, [env,] x, u, NodeQuadratic<nx, nu>& out)`: adds |r|^2,
/// 2 J'J and 2 J'r to `out` directly, for a term that knows them more cheaply than Ocp's
/// products over evaluate()'s Jacobians (a residual linear in x or u, whose J'J is fixed by
/// its weights; a Jacobian with known zero columns or unused rows). It must agree with
/// evaluate(): Ocp then uses it for the quadratic model and evaluate() for everything else
/// (tests/costs/test_cost_terms.cpp compares the two).
/// For the exact Hessian (Ocp::add_curvature), optionally `linear_residual = true` (r affine:
/// nothing beyond Gauss-Newton), or `add_cost_curvature(ctx, [env,] x, u, scale, H)`: adds
/// scale sum_i r_i d^2 r_i / d(x, u)^2 at x to the (nx + nu) square H, evaluating r itself, or
/// returns false with H untouched where it has no closed form; Ocp differences the Jacobian
/// otherwise.
template <class T, class M>
concept CostTerm =
    requires {
      { T::nr } -> std::convertible_to<int>;
      typename T::Residual;
      typename T::JacobianX;
      typename T::JacobianU;
    } && (T::nr > 0) && std::same_as<typename T::Residual, Vector<T::nr>> &&
    std::same_as<typename T::JacobianX, Matrix<T::nr, M::nx>> &&
    std::same_as<typename T::JacobianU, Matrix<T::nr, M::nu>> &&
    requires(const T& t, const NodeContext& c, const Environment& e, const typename M::State& x,
             const typename M::Input& u, typename T::Residual& r, typename T::JacobianX* jx,
             typename T::JacobianU* ju) {
      { t.name() } -> std::convertible_to<std::string_view>;
      { t.enabled() } -> std::convertible_to<bool>;
      { t.active_at(c) } -> std::convertible_to<bool>;
      requires requires { t.evaluate(c, e, x, u, r, jx, ju); } || requires { t.evaluate(c, x, u, r, jx, ju); };
    };

namespace detail {
// Calls with the shared environment for the terms that declare it, without for the others.
template <class T, class State, class Input, class R, class JX, class JU>
void evaluate_term(const T& t, const NodeContext& c, const Environment& env, const State& x, const Input& u, R& r,
                   JX* Jx, JU* Ju) {
  if constexpr (requires { t.evaluate(c, env, x, u, r, Jx, Ju); }) t.evaluate(c, env, x, u, r, Jx, Ju);
  else t.evaluate(c, x, u, r, Jx, Ju);
}
template <class T, class State, class Input, class Quadratic>
constexpr bool has_gauss_newton = requires(const T& t, const NodeContext& c, const Environment& env, const State& x,
                                           const Input& u, Quadratic& out) { t.add_gauss_newton(c, env, x, u, out); } ||
                                  requires(const T& t, const NodeContext& c, const State& x, const Input& u,
                                           Quadratic& out) { t.add_gauss_newton(c, x, u, out); };
template <class T, class State, class Input, class Quadratic>
void add_term_gauss_newton(const T& t, const NodeContext& c, const Environment& env, const State& x, const Input& u,
                           Quadratic& out) {
  if constexpr (requires { t.add_gauss_newton(c, env, x, u, out); }) t.add_gauss_newton(c, env, x, u, out);
  else t.add_gauss_newton(c, x, u, out);
}
template <class T, class State, class Input, class Hessian>
constexpr bool has_cost_curvature =
    requires(const T& t, const NodeContext& c, const Environment& env, const State& x, const Input& u, Hessian& H) {
      { t.add_cost_curvature(c, env, x, u, 1.0, H) } -> std::convertible_to<bool>;
    } || requires(const T& t, const NodeContext& c, const State& x, const Input& u, Hessian& H) {
      { t.add_cost_curvature(c, x, u, 1.0, H) } -> std::convertible_to<bool>;
    };
template <class T, class State, class Input, class Hessian>
bool add_cost_curvature(const T& t, const NodeContext& c, const Environment& env, const State& x, const Input& u,
                        double scale, Hessian& H) {
  if constexpr (requires { t.add_cost_curvature(c, env, x, u, scale, H); })
    return t.add_cost_curvature(c, env, x, u, scale, H);
  else return t.add_cost_curvature(c, x, u, scale, H);
}
}  // namespace detail

/// Residual and Jacobian storage of a term, sized at compile time.
template <int NR, int NX, int NU>
struct TermTypes {
  static constexpr int nr = NR;
  using Residual = Vector<NR>;
  using JacobianX = Matrix<NR, NX>;
  using JacobianU = Matrix<NR, NU>;
};

namespace detail {
/// Compiled once in libsightline (src/weights.cpp), so that Eigen's eigensolver is not
/// instantiated in every translation unit that includes a cost term.
Eigen::MatrixXd weight_sqrt(std::string_view field, const Eigen::Ref<const Eigen::MatrixXd>& W);
}  // namespace detail

/// Symmetric square root S of a symmetric positive semidefinite W (S S = W), validated:
/// W must be finite, symmetric and positive semidefinite to a relative tolerance of 1e-12, or
/// InvalidArgument names the field and the offending entry (configuration time; allocates).
template <int N>
Matrix<N, N> weight_sqrt(std::string_view field, const Matrix<N, N>& W) {
  return detail::weight_sqrt(field, W);
}

}  // namespace sightline
