#pragma once
// The paper's problem as one type: navigation + action + perception + avoidance on the
// quadrotor model, with the reference implementation's defaults (docs/math.md).

#include "sightline/costs/action_cost.hpp"
#include "sightline/costs/avoidance_cost.hpp"
#include "sightline/costs/navigation_cost.hpp"
#include "sightline/costs/perception_cost.hpp"
#include "sightline/ocp/ocp.hpp"

namespace sightline {

using PaperOcp = Ocp<QuadrotorModel, NavigationCost, ActionCost, PerceptionCost, AvoidanceCost>;

/// The paper's OCP: N = 10, dt = 0.2 s, the reference's weights, bounds and camera.
inline PaperOcp make_paper_ocp(const OcpSettings<QuadrotorModel>& settings = {},
                               const QuadrotorParams& model = {}, const PerceptionParams& perception = {}) {
  return PaperOcp(QuadrotorModel(model),
                  {NavigationCost(), ActionCost(ActionCost::default_R(), QuadrotorModel(model).hover_input()),
                   PerceptionCost(perception), AvoidanceCost()},
                  settings);
}

/// The hover state at position p facing `yaw`, and the matching navigation reference.
inline QuadrotorModel::State hover_state(const Vector3& p, double yaw = 0.0) {
  QuadrotorModel::State x = QuadrotorModel::State::Zero();
  x.segment<3>(QuadrotorModel::kPx) = p;
  x[QuadrotorModel::kYaw] = yaw;
  return x;
}

}  // namespace sightline
