#pragma once
// The paper's minimum-distance constraint as a path-constraint term, one row per obstacle:
//   c_i(x) = d_i' W_i d_i - d_min,i >= 0,  d_i = p_WB - o_i(t),  dc_i/dp = 2 W_i d_i.
//
// Swept form (sweep on). Shooting nodes are 0.2 s apart: at 3-4 m/s a plan can pass through
// an ellipsoid between two nodes. With the sweep, the row of node k instead bounds the closest
// approach over the interval [t_k - h, t_k] that ends at the node (h the shooting interval),
// with both the vehicle and the obstacle moving at constant velocity back from the node:
//   d(tau) = d_k - tau dv,  dv = v_k - v_o,   f(tau) = d(tau)' W d(tau),
//   tau* = clamp(d_k' W dv / (dv' W dv), 0, h),   c_i(x) = f(tau*) - d_min,i.
// tau* minimises f over [0, h], so by the envelope theorem the Jacobian is the partial one at
// fixed tau*: dc/dp = 2 W d(tau*), dc/dv = -2 tau* W d(tau*). The row is C1 in x; it equals
// the node-only row when the closest approach is at the node itself (tau* = 0).
//
// Speed margin (speed_margin = kappa > 0 [s]). The row also subtracts a margin that grows with
// the rate at which the node closes on the ellipsoid, s = -dq/dt = -2 d_k' W dv [1/s]
// (q = d'Wd, d_k the node's offset):
//   c_i(x) = f(tau*) - d_min,i - kappa phi(s),
//   phi(s) = 0 (s <= 0), s^2 / (2 delta) (0 < s < delta), s - delta/2 (s >= delta),
// a ramp smoothed to C1 over delta = speed_margin_smoothing [1/s]. Approaching (s > delta) the
// row is q + kappa dq/dt >= d_min (+ delta/2): q predicted kappa seconds ahead at the current
// rate, or the barrier condition dq/dt >= -(q - d_min)/kappa; receding it is today's row, so
// kappa = 0 is today's row exactly. With phi' = 0 for s <= 0, min(s/delta, 1) above, and
// ds/dp = -2 W dv, ds/dv = -2 W d_k, the margin adds to the Jacobian above
//   dc/dp += 2 kappa phi'(s) W dv,   dc/dv += 2 kappa phi'(s) W d_k.
// With the sweep the margin is nonzero only where tau* = 0 (s > 0 means d_k' W dv < 0, which
// clamps tau* to 0), so the row stays C1 and its other terms keep the envelope Jacobian.
//
// The obstacles are the shared scene's (Environment::obstacles): the avoidance cost reads the
// same set. Any model whose state holds a position and a velocity at `position_index` and
// `velocity_index` can use it (ObstacleDistanceT); ObstacleDistance is the quadrotor's.

#include <algorithm>
#include <span>
#include <string_view>

#include "sightline/constraints/path_constraint.hpp"
#include "sightline/core/environment.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

struct ObstacleDistanceSettings {
  ConstraintMode mode = ConstraintMode::soft;  ///< how the rows enter the problem
  SlackPenalty penalty{};                      ///< per unit of d'Wd below d_min
  /// Each node's row bounds the closest approach over the interval that ends at the node
  /// (constant velocities back from it), not the node alone: no passing between nodes.
  /// Off by default: the paper's node rows; the flight scenarios turn it on.
  bool sweep = false;
  /// kappa [s]: the row's margin per unit of closing rate of d'Wd (see the file comment);
  /// 0: off, the rows above exactly.
  double speed_margin = 0.0;
  /// delta [1/s]: the closing rate over which the margin's ramp is smoothed to C1.
  double speed_margin_smoothing = 1.0;

  void validate() const {
    if (mode != ConstraintMode::off && mode != ConstraintMode::hard && mode != ConstraintMode::soft)
      throw InvalidArgument("ObstacleDistance.mode", fmt::format("{}", static_cast<int>(mode)),
                            "must be off, hard or soft");
    penalty.validate("ObstacleDistance.penalty");
    check::non_negative("ObstacleDistance.speed_margin", speed_margin);
    check::positive("ObstacleDistance.speed_margin_smoothing", speed_margin_smoothing);
  }
};

template <int NX, int PositionIndex, int VelocityIndex>
class ObstacleDistanceT {
 public:
  static_assert(PositionIndex >= 0 && PositionIndex + 3 <= NX && VelocityIndex >= 0 && VelocityIndex + 3 <= NX,
                "the position and the velocity must be three states each inside the state");
  static constexpr int max_rows = kMaxObstacles;
  static constexpr int max_slacks = kMaxObstacles;
  static constexpr int max_two_sided_rows = 0;
  using Settings = ObstacleDistanceSettings;
  using State = Vector<NX>;
  using Values = Vector<max_rows>;
  using Jacobian = Matrix<max_rows, NX>;

  explicit ObstacleDistanceT(const Settings& s = {}) { set_settings(s); }

  [[nodiscard]] std::string_view name() const noexcept { return "obstacle_distance"; }
  [[nodiscard]] const Settings& settings() const noexcept { return s_; }
  void set_settings(const Settings& s) {
    s.validate();
    s_ = s;
  }
  void set_mode(ConstraintMode m, const SlackPenalty& p) {
    Settings next = s_;
    next.mode = m;
    next.penalty = p;
    set_settings(next);
  }
  [[nodiscard]] ConstraintMode mode() const noexcept { return s_.mode; }
  [[nodiscard]] const SlackPenalty& slack_penalty() const noexcept { return s_.penalty; }
  [[nodiscard]] int slacks_in_use(const Environment& env) const noexcept {
    return s_.mode == ConstraintMode::soft ? env.obstacles.size() : 0;
  }
  /// The rows append_rows() appends at a node, without evaluating them.
  [[nodiscard]] int rows_in_use(const NodeContext&, const Environment& env) const noexcept {
    return s_.mode == ConstraintMode::off ? 0 : env.obstacles.size();
  }

  /// c_i(x) for the obstacles present, rows [0, env.obstacles.size()); the rest are zero.
  /// `sweep` >= 0 is the length [s] of the interval before the node whose closest approach the
  /// row bounds (0: the node alone); `speed_margin` >= 0 is kappa [s] and `smoothing` > 0
  /// delta [1/s] of the speed margin (0: none).
  static void distances(const NodeContext& c, const Environment& env, const State& x, Values& g,
                        Jacobian* J = nullptr, double sweep = 0.0, double speed_margin = 0.0,
                        double smoothing = 1.0) {
    g.setZero();
    if (J) set_zero(*J);
    const ObstacleSet& obs = env.obstacles;
    for (int i = 0; i < obs.size(); ++i) {
      const Vector3 w = obs.weights(i);
      const Vector3 dk = x.template segment<3>(PositionIndex) - obs.predicted_position(i, c.t);
      Vector3 d = dk;
      double tau = 0.0;
      Vector3 dv = Vector3::Zero();
      if (sweep > 0.0 || speed_margin > 0.0) dv = x.template segment<3>(VelocityIndex) - obs[i].velocity;
      const Vector3 Wdv = w.cwiseProduct(dv);
      if (sweep > 0.0) {
        const double curvature = dv.dot(Wdv);
        // Closest approach back in time; a relative speed of ~0 leaves tau = 0.
        if (curvature > 1e-12) tau = std::clamp(d.dot(Wdv) / curvature, 0.0, sweep);
        d -= tau * dv;
      }
      const Vector3 Wd = w.cwiseProduct(d);
      g[i] = d.dot(Wd) - obs[i].d_min;
      // The speed margin on the node's closing rate s = -2 d_k' W dv, and phi'(s).
      double slope = 0.0;
      if (speed_margin > 0.0) {
        const double s = -2.0 * dk.dot(Wdv);
        if (s > 0.0) {
          const double phi = s < smoothing ? 0.5 * s * s / smoothing : s - 0.5 * smoothing;
          slope = s < smoothing ? s / smoothing : 1.0;
          g[i] -= speed_margin * phi;
        }
      }
      if (J) {
        J->template block<1, 3>(i, PositionIndex) = 2.0 * Wd.transpose();
        if (tau > 0.0) J->template block<1, 3>(i, VelocityIndex) = -2.0 * tau * Wd.transpose();
        if (slope > 0.0) {
          const double k = 2.0 * speed_margin * slope;
          J->template block<1, 3>(i, PositionIndex) += k * Wdv.transpose();
          J->template block<1, 3>(i, VelocityIndex) += k * w.cwiseProduct(dk).transpose();
        }
      }
    }
  }

  /// One row d'Wd >= d_min per obstacle present (PathConstraint).
  template <class Rows>
  void append_rows(const NodeContext& c, const Environment& env, const State& x, Rows& rows, int slack_offset,
                   bool jacobian) const {
    if (s_.mode == ConstraintMode::off || env.obstacles.size() == 0) return;
    Values g;
    Jacobian J;
    distances(c, env, x, g, jacobian ? &J : nullptr, s_.sweep ? c.dt : 0.0, s_.speed_margin,
              s_.speed_margin_smoothing);
    const bool soft = s_.mode == ConstraintMode::soft;
    for (int i = 0; i < env.obstacles.size(); ++i) {
      const int r = rows.add(g[i] + env.obstacles[i].d_min, env.obstacles[i].d_min, kInf, soft ? slack_offset + i : -1);
      if (jacobian) rows.J.row(r) = J.row(i);
    }
  }

  /// The node rows' curvature in closed form, d^2 (d'Wd) = 2 W on the position block; the
  /// swept rows' and those with a speed margin are left to differences.
  template <class Hessian>
  void add_row_curvature(const NodeContext&, const Environment& env, const State&, std::span<double> y,
                         Hessian& H) const {
    if (s_.mode == ConstraintMode::off || s_.sweep || s_.speed_margin > 0.0) return;
    for (int i = 0; i < env.obstacles.size(); ++i) {
      const auto r = static_cast<std::size_t>(i);
      if (y[r] == 0.0) continue;
      H.template block<3, 3>(PositionIndex, PositionIndex).diagonal() += 2.0 * y[r] * env.obstacles.weights(i);
      y[r] = 0.0;
    }
  }

 private:
  Settings s_;
};

using ObstacleDistance = ObstacleDistanceT<QuadrotorModel::nx, QuadrotorModel::kPx, QuadrotorModel::kVx>;

}  // namespace sightline
