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

  void validate() const {
    if (mode != ConstraintMode::off && mode != ConstraintMode::hard && mode != ConstraintMode::soft)
      throw InvalidArgument("ObstacleDistance.mode", fmt::format("{}", static_cast<int>(mode)),
                            "must be off, hard or soft");
    penalty.validate("ObstacleDistance.penalty");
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
  /// row bounds (0: the node alone).
  static void distances(const NodeContext& c, const Environment& env, const State& x, Values& g,
                        Jacobian* J = nullptr, double sweep = 0.0) {
    g.setZero();
    if (J) set_zero(*J);
    const ObstacleSet& obs = env.obstacles;
    for (int i = 0; i < obs.size(); ++i) {
      const Vector3 w = obs.weights(i);
      Vector3 d = x.template segment<3>(PositionIndex) - obs.predicted_position(i, c.t);
      double tau = 0.0;
      Vector3 dv = Vector3::Zero();
      if (sweep > 0.0) {
        dv = x.template segment<3>(VelocityIndex) - obs[i].velocity;
        const Vector3 Wdv = w.cwiseProduct(dv);
        const double curvature = dv.dot(Wdv);
        // Closest approach back in time; a relative speed of ~0 leaves tau = 0.
        if (curvature > 1e-12) tau = std::clamp(d.dot(Wdv) / curvature, 0.0, sweep);
        d -= tau * dv;
      }
      const Vector3 Wd = w.cwiseProduct(d);
      g[i] = d.dot(Wd) - obs[i].d_min;
      if (J) {
        J->template block<1, 3>(i, PositionIndex) = 2.0 * Wd.transpose();
        if (tau > 0.0) J->template block<1, 3>(i, VelocityIndex) = -2.0 * tau * Wd.transpose();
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
    distances(c, env, x, g, jacobian ? &J : nullptr, s_.sweep ? c.dt : 0.0);
    const bool soft = s_.mode == ConstraintMode::soft;
    for (int i = 0; i < env.obstacles.size(); ++i) {
      const int r = rows.add(g[i] + env.obstacles[i].d_min, env.obstacles[i].d_min, kInf, soft ? slack_offset + i : -1);
      if (jacobian) rows.J.row(r) = J.row(i);
    }
  }

  /// The node rows' curvature in closed form, d^2 (d'Wd) = 2 W on the position block; the
  /// swept rows' is left to differences.
  template <class Hessian>
  void add_row_curvature(const NodeContext&, const Environment& env, const State&, std::span<double> y,
                         Hessian& H) const {
    if (s_.mode == ConstraintMode::off || s_.sweep) return;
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
