#pragma once
// sightline::Ocp: an optimal control problem in multiple-shooting form, composed of a model
// and terms,
//   min  sum_{k<N} sum_costs |r(x_k, u_k)|^2 + sum_costs |r_N(x_N)|^2 + sum_s (rho1 s + rho2 s^2)
//   s.t. x_0 = x0,  x_{k+1} = Phi(x_k, u_k),  u_lb <= u_k <= u_ub,  |u_k - u_{k-1}| <= du_max,
//        lower <= g(x_k) <= upper  (k = 1..N) for every path-constraint term,
// each path row hard or softened by a slack s >= 0 of its term. Every term is a CostTerm or a
// PathConstraint of the model; their order is the order of the costs' sums and of the rows.
// It only evaluates; RtiSolver, SqpSolver and IpoptSolver (through OcpNlp) solve it.

#include <algorithm>
#include <array>
#include <cstddef>
#include <span>
#include <tuple>
#include <type_traits>
#include <utility>

#include "sightline/constraints/path_constraint.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/core/types.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/models/dynamics_model.hpp"
#include "sightline/models/rk4.hpp"
#include "sightline/ocp/curvature.hpp"
#include "sightline/ocp/gauss_newton.hpp"

namespace sightline {

/// A term of Ocp<Model, ...>: a cost or a path constraint of the model.
template <class T, class Model>
concept OcpTerm = CostTerm<T, Model> || PathConstraint<T, Model>;

namespace detail {
/// One readable error per bad term, naming it and both concepts.
template <class T, class Model>
constexpr bool check_ocp_term() {
  static_assert(OcpTerm<T, Model>,
                "sightline::Ocp: this term is neither a sightline::CostTerm nor a sightline::PathConstraint "
                "of the model (see costs/cost_term.hpp and constraints/path_constraint.hpp)");
  static_assert(!(CostTerm<T, Model> && PathConstraint<T, Model>),
                "sightline::Ocp: a term is a sightline::CostTerm or a sightline::PathConstraint, not both");
  return true;
}
}  // namespace detail

template <DynamicsModel Model>
struct OcpSettings {
  using Input = typename Model::Input;

  int horizon = 10;            ///< N, shooting intervals [-]
  double dt = 0.2;             ///< shooting interval [s] (T_H = N dt = 2 s)
  Rk4Settings integrator{};    ///< RK4 sub-steps per interval
  Input u_lb = lower_default();  ///< input lower bounds u_lb
  Input u_ub = upper_default();  ///< input upper bounds u_ub
  /// Input-rate bound |u_k - u_{k-1}| <= du_max per entry (kInf: none); u_{-1} is the last
  /// applied command (Ocp::set_last_input).
  Input du_max = Input::Constant(kInf);

  void validate() const {
    if (horizon < 1 || horizon > 1000)
      throw InvalidArgument("OcpSettings.horizon", fmt::format("{}", horizon), "must lie in [1, 1000]");
    check::positive("OcpSettings.dt", dt);
    integrator.validate();
    for (int i = 0; i < Model::nu; ++i) {
      if (std::isnan(u_lb[i]) || std::isnan(u_ub[i]) || !(u_lb[i] <= u_ub[i]))
        throw InvalidArgument(fmt::format("OcpSettings.u_lb[{}]", i), fmt::format("{} (u_ub {})", u_lb[i], u_ub[i]),
                              "must not exceed u_ub");
      // [+inf, +inf] or [-inf, -inf]: no finite command lies inside (kInf = 1e20 is "no bound").
      if ((std::isinf(u_lb[i]) && u_lb[i] > 0.0) || (std::isinf(u_ub[i]) && u_ub[i] < 0.0))
        throw InvalidArgument(fmt::format("OcpSettings.u_lb[{}]", i), fmt::format("{} (u_ub {})", u_lb[i], u_ub[i]),
                              "the bounds must admit a finite value");
      if (std::isnan(du_max[i]) || !(du_max[i] > 0.0))
        throw InvalidArgument(fmt::format("OcpSettings.du_max[{}]", i), fmt::format("{}", du_max[i]), "must be > 0");
    }
  }

 private:
  static Input lower_default() {
    if constexpr (requires { Model::input_lower_bound(); }) return Model::input_lower_bound();
    else return Input::Constant(-kInf);
  }
  static Input upper_default() {
    if constexpr (requires { Model::input_upper_bound(); }) return Model::input_upper_bound();
    else return Input::Constant(kInf);
  }
};

/// Which Hessian a solver's quadratic models use (docs/solver.md, "Exact Hessian").
enum class HessianModel {
  gauss_newton,  ///< 2 J'J of the cost residuals: positive semidefinite, linear convergence
  exact,         ///< the Lagrangian's: costs, dynamics and path rows (Ocp::add_curvature)
};

[[nodiscard]] constexpr std::string_view to_string(HessianModel h) noexcept {
  switch (h) {
    case HessianModel::gauss_newton: return "gauss_newton";
    case HessianModel::exact: return "exact";
  }
  return "unknown";
}

template <DynamicsModel Model, class... Terms>
class Ocp {
  static_assert((detail::check_ocp_term<Terms, Model>() && ...));
  template <class T>
  static constexpr bool is_constraint = PathConstraint<T, Model>;
  template <class T>
  static constexpr int slacks_of() {
    if constexpr (is_constraint<T>) return T::max_slacks;
    else return 0;
  }
  template <class T>
  static constexpr int rows_of() {
    if constexpr (is_constraint<T>) return T::max_rows;
    else return 0;
  }
  template <class T>
  static constexpr int two_sided_rows_of() {
    if constexpr (is_constraint<T>) return T::max_two_sided_rows;
    else return 0;
  }
  /// First slack of term I: the constraint terms' slacks follow each other in their order.
  template <std::size_t I>
  static constexpr int slack_offset() {
    constexpr std::array<int, sizeof...(Terms)> n{slacks_of<Terms>()...};
    int o = 0;
    for (std::size_t i = 0; i < I; ++i) o += n[i];
    return o;
  }

 public:
  static constexpr int nx = Model::nx;
  static constexpr int nu = Model::nu;
  /// Slack capacity: the constraint terms' together (at least one, so that every size is
  /// positive; a slack no term owns is never in use).
  static constexpr int max_slacks = std::max(1, (0 + ... + slacks_of<Terms>()));
  /// Path rows a node can have, and how many of them two-sided: the constraint terms' together.
  static constexpr int max_rows = std::max(1, (0 + ... + rows_of<Terms>()));
  static constexpr int max_two_sided_rows = (0 + ... + two_sided_rows_of<Terms>());
  static constexpr int num_constraint_terms = (0 + ... + int{is_constraint<Terms>});
  using ModelType = Model;
  using State = typename Model::State;
  using Input = typename Model::Input;
  using StateJacobian = typename Model::StateJacobian;
  using InputJacobian = typename Model::InputJacobian;
  using Settings = OcpSettings<Model>;
  using Quadratic = NodeQuadratic<nx, nu>;
  using Rows = PathRows<nx, max_rows>;
  using Slacks = Vector<max_slacks>;
  static constexpr int nz = nx + nu;
  using Hessian = Matrix<nz, nz>;
  /// One multiplier per path row of a node, in path_rows() order.
  using RowMultipliers = std::array<double, Rows::capacity>;
  using CurvatureWorkspace = typename Rk4<Model>::CurvatureWorkspace;

  explicit Ocp(Model model = Model{}, std::tuple<Terms...> terms = {}, const Settings& settings = {})
      : model_(std::move(model)), terms_(std::move(terms)), rk_(settings.integrator) {
    settings.validate();
    s_ = settings;
    std::apply([&](auto&... t) { (set_term_horizon(t), ...); }, terms_);
    u_prev_ = hover();
  }

  // ------------------------------------------------------------------ configuration
  [[nodiscard]] const Model& model() const noexcept { return model_; }
  [[nodiscard]] const Settings& settings() const noexcept { return s_; }
  [[nodiscard]] int horizon() const noexcept { return s_.horizon; }
  [[nodiscard]] double dt() const noexcept { return s_.dt; }
  /// The shared scene (target, obstacles) the terms that declare it read.
  [[nodiscard]] const Environment& environment() const noexcept { return env_; }

  /// Terms by position or by type (weights, references, constraint settings, on/off).
  template <std::size_t I>
  [[nodiscard]] auto& term() noexcept { return std::get<I>(terms_); }
  template <std::size_t I>
  [[nodiscard]] const auto& term() const noexcept { return std::get<I>(terms_); }
  template <class T>
  [[nodiscard]] T& term() noexcept { return std::get<T>(terms_); }
  template <class T>
  [[nodiscard]] const T& term() const noexcept { return std::get<T>(terms_); }
  [[nodiscard]] std::tuple<Terms...>& terms() noexcept { return terms_; }
  [[nodiscard]] const std::tuple<Terms...>& terms() const noexcept { return terms_; }

  /// The hover input of the model if it has one, else zero.
  [[nodiscard]] Input hover() const {
    if constexpr (requires { model_.hover_input(); }) return model_.hover_input();
    else return Input::Zero();
  }

  // ------------------------------------------------------------------ run-time setters
  // None allocates; invalid values throw InvalidArgument naming the field and leave the
  // problem as it was.
  void set_target(const Vector3& p_WL) {
    check::finite("Ocp.target", p_WL);
    env_.target = p_WL;
  }
  void set_obstacle(int i, const Obstacle& o) { env_.obstacles.set(i, o); }
  void add_obstacle(const Obstacle& o) { env_.obstacles.push_back(o); }
  void clear_obstacles() noexcept { env_.obstacles.clear(); }
  /// Replaces all obstacles at once (validated before anything changes).
  template <class Range>
  void set_obstacles(const Range& obstacles) {
    ObstacleSet next(env_.obstacles.shaping());
    for (const Obstacle& o : obstacles) next.push_back(o);
    env_.obstacles = next;
  }
  void set_ellipsoid_shaping(const EllipsoidShaping& s) { env_.obstacles.set_shaping(s); }

  void set_input_bounds(const Input& lb, const Input& ub) {
    Settings next = s_;
    next.u_lb = lb;
    next.u_ub = ub;
    next.validate();
    s_ = next;
  }
  void set_rate_bounds(const Input& du_max) {
    Settings next = s_;
    next.du_max = du_max;
    next.validate();
    s_ = next;
  }
  /// u_{-1}: the command applied last, for the input-rate bound on u_0.
  void set_last_input(const Input& u) {
    check::finite("Ocp.last_input", u);
    u_prev_ = u;
  }
  [[nodiscard]] const Input& last_input() const noexcept { return u_prev_; }

  // ------------------------------------------------------------------ evaluation
  [[nodiscard]] NodeContext node(int k) const noexcept {
    return NodeContext{k, k * s_.dt, k == s_.horizon, s_.dt};
  }

  void integrate(const State& x, const Input& u, State& x_next) const { rk_.integrate(model_, x, u, s_.dt, x_next); }
  void integrate(const State& x, const Input& u, State& x_next, StateJacobian& A, InputJacobian& B) const {
    rk_.integrate(model_, x, u, s_.dt, x_next, A, B);
  }

  /// Cost of node k (0..N; u ignored at N).
  [[nodiscard]] double node_cost(int k, const State& x, const Input& u) const {
    const NodeContext c = node(k);
    double sum = 0.0;
    for_each_cost([&](const auto& t) { sum += term_cost(t, c, x, u); });
    return sum;
  }

  /// Gauss-Newton model of node k's cost (Hessian 2 J'J, gradient 2 J'r). Allocation-free.
  void node_quadratic(int k, const State& x, const Input& u, Quadratic& out) const {
    const NodeContext c = node(k);
    set_zero(out.Q);
    set_zero(out.S);
    set_zero(out.R);
    out.q.setZero();
    out.r.setZero();
    out.cost = 0.0;
    for_each_cost([&](const auto& t) { accumulate(t, c, x, u, out); });
  }

  /// Whether slack s is in use (the rest are fixed at zero).
  [[nodiscard]] int slack_in_use(int s) const noexcept {
    int in_use = 0;
    for_each_constraint([&](const auto& t, int offset) {
      using T = std::remove_cvref_t<decltype(t)>;
      if (s >= offset && s < offset + T::max_slacks) in_use = s - offset < detail::slacks_in_use(t, env_);
    });
    return in_use;
  }
  [[nodiscard]] const SlackPenalty& slack_penalty(int s) const noexcept {
    static const SlackPenalty unowned{};
    const SlackPenalty* p = &unowned;
    for_each_constraint([&](const auto& t, int offset) {
      using T = std::remove_cvref_t<decltype(t)>;
      if (s >= offset && s < offset + T::max_slacks) p = &t.slack_penalty();
    });
    return *p;
  }
  [[nodiscard]] double slack_cost(const Slacks& sl) const {
    double c = 0.0;
    for (int s = 0; s < max_slacks; ++s)
      if (slack_in_use(s)) c += slack_penalty(s).l1 * sl[s] + slack_penalty(s).l2 * sl[s] * sl[s];
    return c;
  }

  /// Path rows at node k (1..N), every constraint term's in order, with their Jacobian when
  /// `jacobian`.
  void path_rows(int k, const State& x, Rows& rows, bool jacobian = true) const {
    rows.clear();
    if constexpr (num_constraint_terms > 0) {
      const NodeContext c = node(k);
      for_each_constraint(
          [&](const auto& t, int offset) { detail::append_rows(t, c, env_, x, rows, offset, jacobian); });
    } else {
      (void)k;
      (void)x;
      (void)jacobian;
    }
  }

  /// Worst violation of the hard path rows and of the soft rows beyond their slack at node k.
  [[nodiscard]] double path_violation(int k, const State& x, const Slacks& sl) const {
    Rows rows;
    path_rows(k, x, rows, false);
    return row_violation(rows, sl);
  }

  /// path_violation() from rows already evaluated (path_rows with or without the Jacobian
  /// gives the same g): 0 if every row holds.
  [[nodiscard]] static double row_violation(const Rows& rows, const Slacks& sl) {
    double v = 0.0;
    for (int r = 0; r < rows.count; ++r) {
      const double s = rows.slack[r] >= 0 ? sl[rows.slack[r]] : 0.0;
      v = std::max({v, rows.lower[r] - s - rows.g[r], rows.g[r] - rows.upper[r] - s});
    }
    return v;
  }

  /// Bounds of u_k, intersected with the rate bound around u_{-1} for k = 0.
  void input_bounds(int k, Input& lb, Input& ub) const {
    lb = s_.u_lb;
    ub = s_.u_ub;
    if (k == 0) {
      for (int i = 0; i < nu; ++i) {
        if (s_.du_max[i] >= kInf) continue;
        // u_{-1} is clamped into the box first, so the intersection is never empty.
        const double up = std::clamp(u_prev_[i], s_.u_lb[i], s_.u_ub[i]);
        lb[i] = std::max(lb[i], up - s_.du_max[i]);
        ub[i] = std::min(ub[i], up + s_.du_max[i]);
      }
    }
  }
  [[nodiscard]] bool has_rate_bounds() const noexcept { return (s_.du_max.array() < kInf).any(); }

  /// Storage for add_curvature(), sized once so that it does not allocate.
  [[nodiscard]] CurvatureWorkspace curvature_workspace() const { return rk_.curvature_workspace(); }

  /// Adds to H (over z = (x_k, u_k)) the curvature that node_quadratic()'s Gauss-Newton model
  /// leaves out, so that Q, S, R plus H is the Hessian of node k's part of the Lagrangian
  ///   cost_weight * sum_costs |r|^2 + lambda' Phi(x_k, u_k) + sum_r y_r g_r(x_k):
  ///  - cost_weight * 2 sum_i r_i d^2 r_i for every cost whose residual is not affine
  ///    (`linear_residual`): closed form when the term has add_cost_curvature(), else
  ///    forward differences of its analytic Jacobian (ocp/curvature.hpp);
  ///  - d^2 (lambda' Phi) for k < N (lambda: the multiplier of x_{k+1} = Phi(x_k, u_k)), by
  ///    Rk4::curvature when the model has dynamics_curvature(), else by differences of A, B;
  ///  - sum_r y_r d^2 g_r for k >= 1: each constraint term's closed form where it has one,
  ///    forward differences of the rows' Jacobian for the rest.
  /// At k = N the input rows and columns are left as they are. Allocation-free.
  void add_curvature(int k, const State& x, const Input& u, double cost_weight, const State& lambda,
                     const RowMultipliers& y, CurvatureWorkspace& ws, Hessian& H) const {
    const NodeContext c = node(k);
    if (cost_weight != 0.0)
      for_each_cost([&](const auto& t) { detail::add_term_curvature(t, c, env_, x, u, cost_weight, H); });
    if (k < s_.horizon && !lambda.isZero(0.0)) {
      State xn;
      StateJacobian A;
      InputJacobian B;
      integrate(x, u, xn, A, B, lambda, ws, H);
    }
    if (k >= 1) add_row_curvature(k, x, y, H);
  }

  /// integrate() with A, B, and H += d^2 (lambda' Phi) / d(x, u)^2 in one pass (the dynamics part
  /// of add_curvature()): Rk4's second-order adjoint when the model has dynamics_curvature(),
  /// else forward differences of A' lambda and B' lambda.
  void integrate(const State& x, const Input& u, State& x_next, StateJacobian& A, InputJacobian& B,
                 const State& lambda, CurvatureWorkspace& ws, Hessian& H) const {
    if constexpr (requires(typename Model::Curvature C) { model_.dynamics_curvature(x, u, lambda, C); }) {
      rk_.integrate(model_, x, u, s_.dt, x_next, A, B, lambda, ws, H);
    } else {
      (void)ws;
      rk_.integrate(model_, x, u, s_.dt, x_next, A, B);
      if (lambda.isZero(0.0)) return;
      State xp;
      detail::add_dynamics_curvature_fd<nx, nu>(
          x, u, A, B, lambda,
          [&](const auto& xs, const auto& us, StateJacobian& Ap, InputJacobian& Bp) {
            rk_.integrate(model_, State(xs), Input(us), s_.dt, xp, Ap, Bp);
          },
          H);
    }
  }

 private:
  /// f(term) for every cost term, in order.
  template <class F>
  void for_each_cost(F&& f) const {
    std::apply([&](const auto&... t) { (visit_cost(f, t), ...); }, terms_);
  }
  template <class F, class T>
  static void visit_cost(F& f, const T& t) {
    if constexpr (!is_constraint<T>) f(t);
  }
  /// f(term, first slack) for every constraint term, in order.
  template <class F>
  void for_each_constraint(F&& f) const {
    [&]<std::size_t... I>(std::index_sequence<I...>) { (visit_constraint<I>(f), ...); }(
        std::index_sequence_for<Terms...>{});
  }
  template <std::size_t I, class F>
  void visit_constraint(F& f) const {
    using T = std::tuple_element_t<I, std::tuple<Terms...>>;
    if constexpr (is_constraint<T>) f(std::get<I>(terms_), slack_offset<I>());
  }

  /// The rows constraint term t has at node c: its rows_in_use() if it has one, else counted
  /// by evaluating them.
  template <class T>
  int rows_of_term(const T& t, const NodeContext& c, const State& x) const {
    if constexpr (requires { t.rows_in_use(c, env_); }) return t.rows_in_use(c, env_);
    else if constexpr (requires { t.rows_in_use(c); }) return t.rows_in_use(c);
    else {
      Rows rows;
      rows.clear();
      detail::append_rows(t, c, env_, x, rows, 0, false);
      return rows.count;
    }
  }

  /// The constraint terms' closed forms on their rows' multipliers, then forward differences
  /// of the rows' Jacobian for the multipliers left.
  void add_row_curvature(int k, const State& x, const RowMultipliers& y, Hessian& H) const {
    if constexpr (num_constraint_terms > 0) {
      bool any = false;
      for (double v : y) any = any || v != 0.0;
      if (!any) return;
      const NodeContext c = node(k);
      RowMultipliers rest = y;  // the multipliers left for differences
      int row = 0;
      for_each_constraint([&](const auto& t, int) {
        const int n = rows_of_term(t, c, x);
        detail::add_row_curvature(t, c, env_, x, std::span<double>(rest.data() + row, static_cast<std::size_t>(n)), H);
        row += n;
      });
      any = false;
      for (double v : rest) any = any || v != 0.0;
      if (!any) return;
      Rows rows;
      path_rows(k, x, rows, true);
      detail::add_row_curvature_fd<nx>(x, rows, rest, [&](const State& xp, Rows& rp) { path_rows(k, xp, rp, true); },
                                       H);
    } else {
      (void)k;
      (void)x;
      (void)y;
      (void)H;
    }
  }

  template <class T>
  void set_term_horizon(T& t) {
    if constexpr (requires { t.set_horizon(1); }) t.set_horizon(s_.horizon);
  }

  template <class T>
  double term_cost(const T& t, const NodeContext& c, const State& x, const Input& u) const {
    if (!t.enabled() || !t.active_at(c)) return 0.0;
    typename T::Residual r;
    detail::evaluate_term(t, c, env_, x, u, r, static_cast<typename T::JacobianX*>(nullptr),
                          static_cast<typename T::JacobianU*>(nullptr));
    return r.squaredNorm();
  }

  template <class T>
  void accumulate(const T& t, const NodeContext& c, const State& x, const Input& u, Quadratic& out) const {
    if (!t.enabled() || !t.active_at(c)) return;
    if constexpr (detail::has_gauss_newton<T, State, Input, Quadratic>) {
      detail::add_term_gauss_newton(t, c, env_, x, u, out);  // the term's own model (cost_term.hpp)
    } else {
      typename T::Residual r;
      typename T::JacobianX Jx;
      typename T::JacobianU Ju;
      detail::evaluate_term(t, c, env_, x, u, r, &Jx, &Ju);
      detail::add_gauss_newton<T::nr, nx, nu>(r, Jx, Ju, c.terminal, out);
    }
  }

  Model model_;
  std::tuple<Terms...> terms_;
  Rk4<Model> rk_;
  Settings s_;
  Environment env_;
  Input u_prev_;
};

}  // namespace sightline
