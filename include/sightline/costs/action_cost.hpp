#pragma once
// Action objective c_a = (u - u_ref)' R (u - u_ref) at every stage node, u_ref hover by
// default: input tracking (tracking_cost.hpp) on the quadrotor with the reference's weights.

#include "sightline/costs/tracking_cost.hpp"
#include "sightline/models/quadrotor_model.hpp"

namespace sightline {

class ActionCost : public InputTrackingCost<QuadrotorModel::nx, QuadrotorModel::nu> {
 public:
  using Model = QuadrotorModel;

  /// Defaults: the reference's, thrust unpenalised, 100 on roll, pitch and yaw-rate commands.
  static Weight default_R() { return Vector<4>(0.0, 100.0, 100.0, 100.0).asDiagonal(); }

  explicit ActionCost(const Weight& R = default_R(), const Input& u_ref = QuadrotorModel().hover_input())
      : InputTrackingCost("action", R, u_ref, "ActionCost") {}
};

}  // namespace sightline
