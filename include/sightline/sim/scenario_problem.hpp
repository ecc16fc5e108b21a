#pragma once
// A scenario's controller section as the paper's problem: every field of ControllerTuning and
// the scenario's camera and target mapped onto the problem's own settings and terms. The one
// place that mapping lives; the NMPC controller, the soak and the tests all build from it.

#include <utility>

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/sim/scenario.hpp"

namespace sightline {

/// What make_paper_ocp() configures, from the scenario.
[[nodiscard]] inline PaperProblemSettings scenario_problem_settings(const Scenario& s) {
  const ControllerTuning& c = s.controller;
  PaperProblemSettings ps;
  ps.ocp.horizon = c.horizon;
  ps.ocp.dt = c.dt;
  ps.ocp.u_lb = c.u_lb;
  ps.ocp.u_ub = c.u_ub;
  ps.model = c.attitude_model.params();
  ps.obstacles.mode = c.obstacle_mode;
  ps.obstacles.sweep = c.obstacle_sweep;
  ps.obstacles.speed_margin = c.speed_margin;
  ps.obstacles.penalty = c.obstacle_penalty;
  ps.perception.camera = s.camera.params();
  ps.perception.h = c.perception_h;
  ps.perception.h_terminal = c.perception_h_terminal;
  return ps;
}

/// The scenario's run-time settings of a problem built from scenario_problem_settings(): the
/// navigation and action weights, the avoidance shape, the target and the ellipsoid shaping.
template <class OcpT>
void configure_for_scenario(OcpT& ocp, const Scenario& s) {
  const ControllerTuning& c = s.controller;
  ocp.template term<NavigationCost>().set_weights(c.q_stage.asDiagonal(), c.q_terminal.asDiagonal());
  ocp.template term<ActionCost>().set_weight(c.r_input.asDiagonal());
  ocp.template term<AvoidanceCost>().set_shape(c.avoidance_shape);
  ocp.set_target(s.target.position);
  ocp.set_ellipsoid_shaping(c.shaping);
}

/// The NMPC's problem of a scenario: PaperOcp with its weights, bounds, camera, target and
/// shaping, plus a user's `extra` terms (PaperOcpWith<Extra...>).
template <class... Extra>
[[nodiscard]] PaperOcpWith<Extra...> make_scenario_ocp(const Scenario& s, Extra... extra) {
  PaperOcpWith<Extra...> ocp = make_paper_ocp(scenario_problem_settings(s), std::move(extra)...);
  configure_for_scenario(ocp, s);
  return ocp;
}

}  // namespace sightline
