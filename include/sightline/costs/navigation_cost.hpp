#pragma once
// Navigation objective c_n = (x - x_ref)' Q (x - x_ref) at every stage node and
// c_f = (x_N - x_ref)' Q_N (x_N - x_ref) at the terminal node, with a per-node reference:
// state tracking (tracking_cost.hpp) on the quadrotor with the reference's weights.

#include "sightline/costs/tracking_cost.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

class NavigationCost : public StateTrackingCost<QuadrotorModel::nx, QuadrotorModel::nu> {
 public:
  using Model = QuadrotorModel;

  /// Defaults: the reference's weights, 100 on every state at stages and at the end.
  static Weight default_Q() { return Weight::Identity() * 100.0; }
  static Weight default_QN() { return Weight::Identity() * 100.0; }

  explicit NavigationCost(const Weight& Q = default_Q(), const Weight& QN = default_QN())
      : StateTrackingCost("navigation", Q, QN, "NavigationCost") {}
};

}  // namespace sightline
