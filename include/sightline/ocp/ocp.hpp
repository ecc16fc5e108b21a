#pragma once
// sightline::Ocp: the paper's optimal control problem in multiple-shooting form,
//   min  sum_{k<N} sum_terms |r(x_k, u_k)|^2 + sum_terms |r_N(x_N)|^2 + sum_s (rho1 s + rho2 s^2)
//   s.t. x_0 = x0,  x_{k+1} = Phi(x_k, u_k),  u_lb <= u_k <= u_ub,  |u_k - u_{k-1}| <= du_max,
//        path rows  lower <= g(x_k) <= upper  (k = 1..N): obstacle distances, field of view,
// each path family hard or softened by one slack s >= 0 per obstacle / image axis.
// It only evaluates; RtiSolver and IpoptSolver (through OcpNlp) solve it.

#include <array>
#include <numbers>
#include <tuple>
#include <type_traits>
#include <utility>

#include "sightline/constraints/obstacle_constraint.hpp"
#include "sightline/core/camera.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/core/types.hpp"
#include "sightline/costs/cost_term.hpp"
#include "sightline/costs/perception_cost.hpp"
#include "sightline/models/rk4.hpp"
#include "sightline/solvers/nlp_problem.hpp"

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

/// Keeps the target's projection inside the image, `margin` pixels from its border.
struct FieldOfViewSettings {
  ConstraintMode mode = ConstraintMode::off;  ///< off by default: the perception cost already centres it
  double margin = 20.0;                       ///< distance kept from the image border [px]
  CameraParams camera{};                      ///< the camera whose image is meant
  SlackPenalty penalty{1e-1, 1e-3};           ///< per pixel of excursion (pixels are large units)

  void validate() const {
    camera.validate();
    check::non_negative("FieldOfViewSettings.margin", margin);
    if (2.0 * margin >= std::min(camera.cols, camera.rows))
      throw InvalidArgument("FieldOfViewSettings.margin", fmt::format("{}", margin), "leaves no image inside");
    penalty.validate("FieldOfViewSettings.penalty");
  }
};

template <class Model>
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
  ConstraintMode obstacle_mode = ConstraintMode::soft;  ///< minimum-distance constraints
  SlackPenalty obstacle_penalty{};                      ///< per unit of d'Wd below d_min
  /// Each node's distance rows bound the closest approach over the interval that ends at the
  /// node (constant velocities back from it), not the node alone: no passing between nodes.
  /// Off by default: the paper's node rows; the flight scenarios turn it on.
  bool obstacle_sweep = false;
  FieldOfViewSettings field_of_view{};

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
    obstacle_penalty.validate("OcpSettings.obstacle_penalty");
    field_of_view.validate();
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

/// The linearised path rows of one node, lower <= g + J dx (+- slack) <= upper.
template <int NX>
struct PathRows {
  static constexpr int capacity = kMaxObstacles + 2;
  int count = 0;
  std::array<double, capacity> g{}, lower{}, upper{};
  std::array<int, capacity> slack{};  ///< slack index, -1 for hard rows
  Matrix<capacity, NX> J;
};

template <class Model, class... Terms>
class Ocp {
 public:
  static constexpr int nx = Model::nx;
  static constexpr int nu = Model::nu;
  static constexpr bool is_quadrotor = std::is_same_v<Model, QuadrotorModel>;
  /// Slack capacity: one per obstacle slot, then one per image axis.
  static constexpr int max_slacks = is_quadrotor ? kMaxObstacles + 2 : 1;
  static constexpr int fov_slack = kMaxObstacles;
  using ModelType = Model;
  using State = typename Model::State;
  using Input = typename Model::Input;
  using StateJacobian = typename Model::StateJacobian;
  using InputJacobian = typename Model::InputJacobian;
  using Settings = OcpSettings<Model>;
  using Quadratic = NodeQuadratic<nx, nu>;
  using Rows = PathRows<nx>;
  using Slacks = Vector<max_slacks>;
  static constexpr int nz = nx + nu;
  using Hessian = Matrix<nz, nz>;
  /// One multiplier per path row of a node, in path_rows() order.
  using RowMultipliers = std::array<double, Rows::capacity>;
  using CurvatureWorkspace = typename Rk4<Model>::CurvatureWorkspace;

  static_assert((CostTerm<Terms, Model> && ...), "every term must satisfy sightline::CostTerm for this model");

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
  [[nodiscard]] const Environment& environment() const noexcept { return env_; }

  /// Terms by position or by type (weights, references, on/off).
  template <std::size_t I>
  [[nodiscard]] auto& term() noexcept { return std::get<I>(terms_); }
  template <std::size_t I>
  [[nodiscard]] const auto& term() const noexcept { return std::get<I>(terms_); }
  template <class T>
  [[nodiscard]] T& term() noexcept { return std::get<T>(terms_); }
  template <class T>
  [[nodiscard]] const T& term() const noexcept { return std::get<T>(terms_); }
  [[nodiscard]] std::tuple<Terms...>& terms() noexcept { return terms_; }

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
  void set_obstacle_mode(ConstraintMode m, const SlackPenalty& p) {
    p.validate("Ocp.obstacle_penalty");
    s_.obstacle_mode = m;
    s_.obstacle_penalty = p;
  }
  void set_field_of_view(const FieldOfViewSettings& f) {
    f.validate();
    s_.field_of_view = f;
  }
  /// u_{-1}: the command applied last, for the input-rate bound on u_0.
  void set_last_input(const Input& u) {
    check::finite("Ocp.last_input", u);
    u_prev_ = u;
  }
  [[nodiscard]] const Input& last_input() const noexcept { return u_prev_; }

  // ------------------------------------------------------------------ evaluation
  [[nodiscard]] NodeContext node(int k) const noexcept { return NodeContext{k, k * s_.dt, k == s_.horizon}; }

  void integrate(const State& x, const Input& u, State& x_next) const { rk_.integrate(model_, x, u, s_.dt, x_next); }
  void integrate(const State& x, const Input& u, State& x_next, StateJacobian& A, InputJacobian& B) const {
    rk_.integrate(model_, x, u, s_.dt, x_next, A, B);
  }

  /// Cost of node k (0..N; u ignored at N).
  [[nodiscard]] double node_cost(int k, const State& x, const Input& u) const {
    const NodeContext c = node(k);
    double sum = 0.0;
    std::apply([&](const auto&... t) { ((sum += term_cost(t, c, x, u)), ...); }, terms_);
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
    std::apply([&](const auto&... t) { (accumulate(t, c, x, u, out), ...); }, terms_);
  }

  /// Number of slack variables in use (the rest are fixed at zero).
  [[nodiscard]] int slack_in_use(int s) const noexcept {
    if constexpr (!is_quadrotor) {
      (void)s;
      return 0;
    } else {
      if (s < kMaxObstacles) return s_.obstacle_mode == ConstraintMode::soft && s < env_.obstacles.size();
      return s_.field_of_view.mode == ConstraintMode::soft;
    }
  }
  [[nodiscard]] const SlackPenalty& slack_penalty(int s) const noexcept {
    return s < kMaxObstacles ? s_.obstacle_penalty : s_.field_of_view.penalty;
  }
  [[nodiscard]] double slack_cost(const Slacks& sl) const {
    double c = 0.0;
    for (int s = 0; s < max_slacks; ++s)
      if (slack_in_use(s)) c += slack_penalty(s).l1 * sl[s] + slack_penalty(s).l2 * sl[s] * sl[s];
    return c;
  }

  /// Path rows at node k (1..N), with their Jacobian when `jacobian`.
  void path_rows(int k, const State& x, Rows& rows, bool jacobian = true) const {
    rows.count = 0;
    if constexpr (is_quadrotor) {
      const NodeContext c = node(k);
      if (s_.obstacle_mode != ConstraintMode::off && env_.obstacles.size() > 0) {
        ObstacleConstraint::Values g;
        ObstacleConstraint::Jacobian J;
        ObstacleConstraint::evaluate(c, env_, x, g, jacobian ? &J : nullptr, s_.obstacle_sweep ? s_.dt : 0.0);
        const bool soft = s_.obstacle_mode == ConstraintMode::soft;
        for (int i = 0; i < env_.obstacles.size(); ++i) {
          const int r = rows.count++;
          rows.g[r] = g[i] + env_.obstacles[i].d_min;  // d'Wd itself
          rows.lower[r] = env_.obstacles[i].d_min;
          rows.upper[r] = kInf;
          rows.slack[r] = soft ? i : -1;
          if (jacobian) rows.J.row(r) = J.row(i);
        }
      }
      const FieldOfViewSettings& f = s_.field_of_view;
      if (f.mode != ConstraintMode::off) {
        Matrix<2, 9> Js;
        const TargetProjection pr =
            project_target(f.camera, x, env_.target, kFovExtensionAngle, jacobian ? &Js : nullptr);
        const double lim[2] = {0.5 * f.camera.cols - f.margin, 0.5 * f.camera.rows - f.margin};
        for (int a = 0; a < 2; ++a) {
          const int r = rows.count++;
          rows.g[r] = pr.s[a];
          rows.lower[r] = -lim[a];
          rows.upper[r] = lim[a];
          rows.slack[r] = f.mode == ConstraintMode::soft ? fov_slack + a : -1;
          if (jacobian) rows.J.row(r) = Js.row(a);
        }
      }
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
  ///   cost_weight * sum_terms |r|^2 + lambda' Phi(x_k, u_k) + sum_r y_r g_r(x_k):
  ///  - cost_weight * 2 sum_i r_i d^2 r_i for every term whose residual is not affine
  ///    (`linear_residual`): closed form when the term has add_cost_curvature(), else
  ///    forward differences of its analytic Jacobian over the columns where it is nonzero;
  ///  - d^2 (lambda' Phi) for k < N (lambda: the multiplier of x_{k+1} = Phi(x_k, u_k)), by
  ///    Rk4::curvature when the model has dynamics_curvature(), else by differences of A, B;
  ///  - sum_r y_r d^2 g_r for k >= 1: forward differences of the rows' Jacobian.
  /// At k = N the input rows and columns are left as they are. Allocation-free.
  void add_curvature(int k, const State& x, const Input& u, double cost_weight, const State& lambda,
                     const RowMultipliers& y, CurvatureWorkspace& ws, Hessian& H) const {
    const NodeContext c = node(k);
    if (cost_weight != 0.0)
      std::apply([&](const auto&... t) { (add_term_curvature(t, c, x, u, cost_weight, H), ...); }, terms_);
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
      const Vector<nz> g0 = stacked(A.transpose() * lambda, B.transpose() * lambda);
      Hessian D;
      StateJacobian Ap;
      InputJacobian Bp;
      State xp;
      for (int j = 0; j < nz; ++j) {
        Vector<nz> z = stacked(x, u);
        const double h = fd_step(z[j]);
        z[j] += h;
        rk_.integrate(model_, z.template head<nx>(), z.template tail<nu>(), s_.dt, xp, Ap, Bp);
        D.col(j) = (stacked(Ap.transpose() * lambda, Bp.transpose() * lambda) - g0) / h;
      }
      H += 0.5 * (D + D.transpose());
    }
  }

  /// Bearing beyond which the FOV row uses the continued projection (outside any image).
  static constexpr double kFovExtensionAngle = 1.2;

 private:
  static Vector<nz> stacked(const Vector<nx>& a, const Vector<nu>& b) {
    Vector<nz> z;
    z << a, b;
    return z;
  }
  /// Forward-difference step for second derivatives from analytic first ones.
  static double fd_step(double v) { return 1.5e-8 * std::max(1.0, std::abs(v)); }

  template <class T>
  void add_term_curvature(const T& t, const NodeContext& c, const State& x, const Input& u, double weight,
                          Hessian& H) const {
    if constexpr (requires { T::linear_residual; }) {
      if constexpr (T::linear_residual) return;
    }
    if (!t.enabled() || !t.active_at(c)) return;
    if constexpr (requires(Hessian& Ht) {
                    { t.add_cost_curvature(c, env_, x, u, weight, Ht) } -> std::convertible_to<bool>;
                  }) {
      // weight |r|^2 has the curvature 2 weight sum_i r_i d^2 r_i (the rest is Gauss-Newton's).
      if (t.add_cost_curvature(c, env_, x, u, 2.0 * weight, H)) return;
    }
    typename T::Residual r;
    {  // forward differences of the analytic Jacobian
      typename T::JacobianX Jx, Jxp;
      typename T::JacobianU Ju, Jup;
      typename T::Residual rp;
      t.evaluate(c, env_, x, u, r, &Jx, &Ju);
      if (r.isZero(0.0)) return;
      const Vector<nz> g0 = stacked(Jx.transpose() * r, Ju.transpose() * r);
      Hessian D = Hessian::Zero();
      const int n = c.terminal ? nx : nz;
      for (int j = 0; j < n; ++j) {
        if ((j < nx ? Jx.col(j).isZero(0.0) : Ju.col(j - nx).isZero(0.0))) continue;
        State xp = x;
        Input up = u;
        const double h = fd_step(j < nx ? x[j] : u[j - nx]);
        if (j < nx) xp[j] += h;
        else up[j - nx] += h;
        t.evaluate(c, env_, xp, up, rp, &Jxp, &Jup);
        D.col(j) = (stacked(Jxp.transpose() * r, Jup.transpose() * r) - g0) / h;
      }
      H += weight * (D + D.transpose());  // 2 weight sym(D)
    }
  }

  /// Closed form for the node-only obstacle rows (d^2 (d'Wd) = 2 W) and the pinhole part of
  /// the field-of-view rows; forward differences of the rows' Jacobian for the rest (swept rows,
  /// the continued projection).
  void add_row_curvature(int k, const State& x, const RowMultipliers& y, Hessian& H) const {
    RowMultipliers rest = y;  // the multipliers left for differences
    if constexpr (is_quadrotor) {
      // path_rows() order: one row per obstacle, then the two image axes.
      int r = 0;
      if (s_.obstacle_mode != ConstraintMode::off) {
        for (int i = 0; i < env_.obstacles.size(); ++i, ++r) {
          if (s_.obstacle_sweep || y[static_cast<std::size_t>(r)] == 0.0) continue;
          H.template block<3, 3>(0, 0).diagonal() += 2.0 * y[static_cast<std::size_t>(r)] * env_.obstacles.weights(i);
          rest[static_cast<std::size_t>(r)] = 0.0;
        }
      }
      const FieldOfViewSettings& f = s_.field_of_view;
      if (f.mode != ConstraintMode::off) {
        const auto a = static_cast<std::size_t>(r);
        const Vector2 rho(y[a], y[a + 1]);
        if (rho.isZero(0.0) || add_projection_curvature(f.camera, x, env_.target, kFovExtensionAngle, rho, H))
          rest[a] = rest[a + 1] = 0.0;
      }
    }
    bool any = false;
    for (double v : rest) any = any || v != 0.0;
    if (!any) return;
    Rows rows;
    path_rows(k, x, rows, true);
    const auto weighted = [&](const Rows& R) {
      Vector<nx> g = Vector<nx>::Zero();
      for (int r = 0; r < R.count; ++r) g += rest[static_cast<std::size_t>(r)] * R.J.row(r).transpose();
      return g;
    };
    const Vector<nx> g0 = weighted(rows);
    Matrix<nx, nx> D = Matrix<nx, nx>::Zero();
    Rows rp;
    for (int j = 0; j < nx; ++j) {
      if (rows.J.col(j).head(rows.count).isZero(0.0)) continue;
      State xp = x;
      const double h = fd_step(x[j]);
      xp[j] += h;
      path_rows(k, xp, rp, true);
      D.col(j) = (weighted(rp) - g0) / h;
    }
    H.template topLeftCorner<nx, nx>() += 0.5 * (D + D.transpose());
  }

  template <class T>
  void set_term_horizon(T& t) {
    if constexpr (requires { t.set_horizon(1); }) t.set_horizon(s_.horizon);
  }

  template <class T>
  static double term_cost(const T& t, const NodeContext& c, const State& x, const Input& u, const Environment& env) {
    if (!t.enabled() || !t.active_at(c)) return 0.0;
    typename T::Residual r;
    t.evaluate(c, env, x, u, r, nullptr, nullptr);
    return r.squaredNorm();
  }
  template <class T>
  double term_cost(const T& t, const NodeContext& c, const State& x, const Input& u) const {
    return term_cost(t, c, x, u, env_);
  }

  template <class T>
  void accumulate(const T& t, const NodeContext& c, const State& x, const Input& u, Quadratic& out) const {
    if (!t.enabled() || !t.active_at(c)) return;
    if constexpr (requires { t.add_gauss_newton(c, env_, x, u, out); }) {
      t.add_gauss_newton(c, env_, x, u, out);  // the term's own model (cost_term.hpp)
    } else {
      typename T::Residual r;
      typename T::JacobianX Jx;
      typename T::JacobianU Ju;
      t.evaluate(c, env_, x, u, r, &Jx, &Ju);
      add_gauss_newton<T::nr>(r, Jx, Ju, c.terminal, out);
    }
  }

  /// out += the Gauss-Newton model of |r|^2: cost |r|^2, 2 J'J, 2 J'r. Flattened (only these
  /// products, not the term's evaluate(), which would make every instantiation several times
  /// larger), and shared by the terms of one residual size.
  template <int nr>
  SIGHTLINE_FLATTEN static void add_gauss_newton(const Vector<nr>& r, const Matrix<nr, nx>& Jx,
                                                 const Matrix<nr, nu>& Ju, bool terminal, Quadratic& out) {
    out.cost += r.squaredNorm();
    // 2 J'J and 2 J'r on the part of J that is not structurally zero: terms fill fixed-capacity
    // rows (the avoidance term one per obstacle slot), and most depend on x or u only. Exact
    // zeros add nothing, so skipping them changes no result.
    int rows = nr;
    while (rows > 0 && r[rows - 1] == 0.0 && Jx.row(rows - 1).isZero(0.0) && Ju.row(rows - 1).isZero(0.0)) --rows;
    if (rows == 0) return;
    int x0 = 0;
    int x1 = nx;
    while (x0 < nx && Jx.col(x0).head(rows).isZero(0.0)) ++x0;
    while (x1 > x0 && Jx.col(x1 - 1).head(rows).isZero(0.0)) --x1;
    const bool has_u = !terminal && !Ju.topRows(rows).isZero(0.0);
    if (rows == nr) {  // all rows: fixed-size products (faster than dynamic blocks)
      if constexpr (nr == nx) {
        // A diagonal Jx (the navigation term with diagonal weights): 2 Jx'Jx is diagonal too.
        // Off-diagonal part zero: its sum of magnitudes (vectorised) is 0, and NaN or inf
        // if any entry is non-finite, which then takes the dense path as before.
        bool diagonal = x0 == 0 && x1 == nx;
        if (diagonal) {
          Matrix<nr, nx> off = Jx;
          off.diagonal().setZero();
          diagonal = off.cwiseAbs().sum() == 0.0;
        }
        if (diagonal) {
          const Vector<nx> dx = Jx.diagonal();
          out.Q.diagonal() += 2.0 * dx.cwiseAbs2();
          out.q += 2.0 * dx.cwiseProduct(r);
          if (has_u) out.S.noalias() += 2.0 * Ju.transpose() * dx.asDiagonal();
          x1 = x0;  // done
        }
      }
      if (x0 == 0 && x1 == nx) {
        out.Q.noalias() += 2.0 * Jx.transpose().lazyProduct(Jx);
        out.q.noalias() += 2.0 * Jx.transpose() * r;
        if (has_u) out.S.noalias() += 2.0 * Ju.transpose().lazyProduct(Jx);
        x1 = x0;  // done
      }
      if (has_u) {
        out.R.noalias() += 2.0 * Ju.transpose().lazyProduct(Ju);
        out.r.noalias() += 2.0 * Ju.transpose() * r;
      }
    } else if (has_u) {
      const auto ju = Ju.topRows(rows);
      out.R.noalias() += 2.0 * ju.transpose().lazyProduct(ju);
      out.r.noalias() += 2.0 * ju.transpose().lazyProduct(r.head(rows));
    }
    if (x1 > x0) {
      const auto jx = Jx.block(0, x0, rows, x1 - x0);
      out.Q.block(x0, x0, x1 - x0, x1 - x0).noalias() += 2.0 * jx.transpose().lazyProduct(jx);
      out.q.segment(x0, x1 - x0).noalias() += 2.0 * jx.transpose().lazyProduct(r.head(rows));
      if (has_u) out.S.middleCols(x0, x1 - x0).noalias() += 2.0 * Ju.topRows(rows).transpose().lazyProduct(jx);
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
