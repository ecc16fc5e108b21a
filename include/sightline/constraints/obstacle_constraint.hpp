#pragma once
// The paper's minimum-distance constraint, one row per obstacle:
//   c_i(x) = d_i' W_i d_i - d_min,i >= 0,  d_i = p_WB - o_i(t),  dc_i/dp = 2 W_i d_i.

#include "sightline/core/environment.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

struct ObstacleConstraint {
  using Model = QuadrotorModel;
  static constexpr int max_rows = kMaxObstacles;
  using Values = Vector<max_rows>;
  using Jacobian = Matrix<max_rows, Model::nx>;

  /// Active rows: one per obstacle present.
  [[nodiscard]] static int rows(const Environment& env) noexcept { return env.obstacles.size(); }

  /// Writes rows [0, rows(env)); the rest are zero.
  static void evaluate(const NodeContext& c, const Environment& env, const Model::State& x, Values& g,
                       Jacobian* J = nullptr) {
    g.setZero();
    if (J) J->setZero();
    const ObstacleSet& obs = env.obstacles;
    for (int i = 0; i < obs.size(); ++i) {
      const Vector3 d = x.segment<3>(Model::kPx) - obs.predicted_position(i, c.t);
      const Vector3 Wd = obs.weights(i).cwiseProduct(d);
      g[i] = d.dot(Wd) - obs[i].d_min;
      if (J) J->block<1, 3>(i, Model::kPx) = 2.0 * Wd.transpose();
    }
  }
};

}  // namespace sightline
