#pragma once
// The paper's problem as one composition of generic parts: navigation + action + perception +
// avoidance costs and the obstacle-distance and field-of-view constraints on the quadrotor
// model, with the reference implementation's defaults (docs/math.md).

#include "sightline/constraints/field_of_view.hpp"
#include "sightline/constraints/obstacle_distance.hpp"
#include "sightline/costs/action_cost.hpp"
#include "sightline/costs/avoidance_cost.hpp"
#include "sightline/costs/navigation_cost.hpp"
#include "sightline/costs/perception_cost.hpp"
#include "sightline/ocp/ocp.hpp"

#include <utility>

namespace sightline {

/// The paper's problem with a user's extra terms (costs or constraints) after its own.
template <class... Extra>
using PaperOcpWith = Ocp<QuadrotorModel, NavigationCost, ActionCost, PerceptionCost, AvoidanceCost, ObstacleDistance,
                         FieldOfView, Extra...>;
using PaperOcp = PaperOcpWith<>;

/// Everything make_paper_ocp() configures; every field's default is the paper's (or its
/// reference implementation's).
struct PaperProblemSettings {
  OcpSettings<QuadrotorModel> ocp{};       ///< horizon, shooting interval, integrator, input bounds
  QuadrotorParams model{};                 ///< the NMPC's internal model
  PerceptionParams perception{};           ///< camera and perception weights
  ObstacleDistanceSettings obstacles{};    ///< the minimum-distance rows
  FieldOfViewSettings field_of_view{};     ///< the image-border rows (off by default)
};

/// The paper's OCP: N = 10, dt = 0.2 s, the reference's weights, bounds and camera; with
/// `extra` terms, PaperOcpWith<Extra...> (examples/custom_cost.cpp).
template <class... Extra>
PaperOcpWith<Extra...> make_paper_ocp(const PaperProblemSettings& s = {}, Extra... extra) {
  const QuadrotorModel model(s.model);
  return PaperOcpWith<Extra...>(model,
                                {NavigationCost(), ActionCost(ActionCost::default_R(), model.hover_input()),
                                 PerceptionCost(s.perception), AvoidanceCost(), ObstacleDistance(s.obstacles),
                                 FieldOfView(s.field_of_view), std::move(extra)...},
                                s.ocp);
}

/// The hover state at position p facing `yaw`, and the matching navigation reference.
inline QuadrotorModel::State hover_state(const Vector3& p, double yaw = 0.0) {
  QuadrotorModel::State x = QuadrotorModel::State::Zero();
  x.segment<3>(QuadrotorModel::kPx) = p;
  x[QuadrotorModel::kYaw] = yaw;
  return x;
}

}  // namespace sightline
