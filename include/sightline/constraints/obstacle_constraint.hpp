#pragma once
// The paper's minimum-distance constraint, one row per obstacle:
//   c_i(x) = d_i' W_i d_i - d_min,i >= 0,  d_i = p_WB - o_i(t),  dc_i/dp = 2 W_i d_i.
//
// Swept form (sweep h > 0). Shooting nodes are 0.2 s apart: at 3-4 m/s a plan can pass
// through an ellipsoid between two nodes. With a sweep, the row of node k instead bounds the
// closest approach over the interval [t_k - h, t_k] that ends at the node, with both the
// vehicle and the obstacle moving at constant velocity back from the node:
//   d(tau) = d_k - tau dv,  dv = v_k - v_o,   f(tau) = d(tau)' W d(tau),
//   tau* = clamp(d_k' W dv / (dv' W dv), 0, h),   c_i(x) = f(tau*) - d_min,i.
// tau* minimises f over [0, h], so by the envelope theorem the Jacobian is the partial one at
// fixed tau*: dc/dp = 2 W d(tau*), dc/dv = -2 tau* W d(tau*). The row is C1 in x; it equals
// the node-only row when the closest approach is at the node itself (tau* = 0).

#include "sightline/core/environment.hpp"
#include "sightline/models/quadrotor_model.hpp"

#include <algorithm>

namespace sightline {

struct ObstacleConstraint {
  using Model = QuadrotorModel;
  static constexpr int max_rows = kMaxObstacles;
  using Values = Vector<max_rows>;
  using Jacobian = Matrix<max_rows, Model::nx>;

  /// Active rows: one per obstacle present.
  [[nodiscard]] static int rows(const Environment& env) noexcept { return env.obstacles.size(); }

  /// Writes rows [0, rows(env)); the rest are zero. `sweep` >= 0 is the length [s] of the
  /// interval before the node whose closest approach the row bounds (0: the node alone).
  static void evaluate(const NodeContext& c, const Environment& env, const Model::State& x, Values& g,
                       Jacobian* J = nullptr, double sweep = 0.0) {
    g.setZero();
    if (J) set_zero(*J);
    const ObstacleSet& obs = env.obstacles;
    for (int i = 0; i < obs.size(); ++i) {
      const Vector3 w = obs.weights(i);
      Vector3 d = x.segment<3>(Model::kPx) - obs.predicted_position(i, c.t);
      double tau = 0.0;
      Vector3 dv = Vector3::Zero();
      if (sweep > 0.0) {
        dv = x.segment<3>(Model::kVx) - obs[i].velocity;
        const Vector3 Wdv = w.cwiseProduct(dv);
        const double curvature = dv.dot(Wdv);
        // Closest approach back in time; a relative speed of ~0 leaves tau = 0.
        if (curvature > 1e-12) tau = std::clamp(d.dot(Wdv) / curvature, 0.0, sweep);
        d -= tau * dv;
      }
      const Vector3 Wd = w.cwiseProduct(d);
      g[i] = d.dot(Wd) - obs[i].d_min;
      if (J) {
        J->block<1, 3>(i, Model::kPx) = 2.0 * Wd.transpose();
        if (tau > 0.0) J->block<1, 3>(i, Model::kVx) = -2.0 * tau * Wd.transpose();
      }
    }
  }
};

}  // namespace sightline
