#pragma once
// The paper's NMPC as a Controller: a multiple-shooting solver on a problem built from the
// scenario (the paper's, or the paper's with a user's extra terms, sim/scenario_problem.hpp),
// fed each step's goal, target and detections. One real-time iteration per step (RtiSolver:
// prepare with the new detections, then feedback), or an SQP capped at
// controller.iterations_per_step (SqpSolver).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <memory>
#include <optional>
#include <utility>

#include "sightline/sim/controller.hpp"
#include "sightline/sim/scenario_problem.hpp"
#include "sightline/solvers/rti_solver.hpp"
#include "sightline/solvers/sqp_solver.hpp"

namespace sightline {

/// The solver settings of a scenario's controller section: its control period, its
/// iterations per step as the iteration cap, and its solver tuning.
[[nodiscard]] inline RtiSettings scenario_rti_settings(const Scenario& s) {
  const SolverTuning& t = s.controller.solver;
  RtiSettings rs;
  rs.control_period = s.controller.control_period;
  rs.max_iterations = s.controller.iterations_per_step;
  rs.tolerance = t.tolerance;
  rs.solve_hessian = t.hessian;
  rs.time_budget_us = t.time_budget_us;
  rs.ipopt_fallback = t.ipopt_fallback;
  rs.ipopt_fallback_budget_s = t.ipopt_fallback_budget_s;
  rs.state_limit = t.state_limit;
  rs.qp_factorization = t.qp_factorization;
  rs.qp_method = t.qp_method;
  return rs;
}

/// OcpT: a quadrotor problem with a NavigationCost (PaperOcp, PaperOcpWith<...>).
template <class OcpT>
class NmpcController final : public Controller {
 public:
  /// The scenario gives the solver settings and the iterations per step; `ocp` is typically
  /// make_scenario_ocp(scenario, extra terms...).
  NmpcController(OcpT ocp, const Scenario& s) : NmpcController(std::move(ocp), scenario_rti_settings(s)) {}
  /// With the solver's settings given whole: one RTI per step (RtiSolver) when
  /// settings.max_iterations is 1, an SQP capped at it otherwise (SqpSolver).
  /// scenario_rti_settings() is the scenario's choice.
  NmpcController(OcpT ocp, const RtiSettings& settings) {
    if (settings.max_iterations == 1)
      rti_.emplace(std::move(ocp), settings);
    else
      sqp_.emplace(std::move(ocp), settings);
  }
  NmpcController(const NmpcController&) = delete;
  NmpcController& operator=(const NmpcController&) = delete;

  void reset(const Observation& first) override {
    apply(first);
    solver().reset(first.state);
  }

  /// Never throws: an observation whose target or a detection the problem rejects (non-finite,
  /// more than kMaxObstacles) leaves the problem as it last was, and the step reports
  /// invalid_input with the command solved on that problem.
  const ControlResult& step(const Observation& obs) override {
    bool rejected = false;
    try {
      apply(obs);
    } catch (const InvalidArgument&) {
      rejected = true;
    }
    if (rti_) rti_->prepare();
    const auto& sum = rti_ ? rti_->feedback(obs.state) : sqp_->solve(obs.state);
    result_.command = sum.command;
    result_.status = rejected ? SolverStatus::invalid_input : sum.status;
    result_.source = sum.source;
    result_.qp_iterations = sum.qp_iterations;
    result_.timing = sum.timing;
    return result_;
  }

  /// The planned position `lead_time` ahead, linear between the nodes (the last node beyond).
  [[nodiscard]] std::optional<Vector3> planned_position(double lead_time) const override {
    const auto& xs = solver().states();
    const double f = std::min(lead_time / solver().ocp().dt(), static_cast<double>(xs.size() - 1));
    const auto k = static_cast<std::size_t>(std::floor(f));
    const std::size_t k1 = std::min(k + 1, xs.size() - 1);
    const double a = f - static_cast<double>(k);
    return Vector3((1.0 - a) * xs[k].template segment<3>(QuadrotorModel::kPx) +
                   a * xs[k1].template segment<3>(QuadrotorModel::kPx));
  }

  /// The solver flown: its problem, trajectory, settings and failure policy (the RTI's or the
  /// SQP's; rti() and sqp() tell which).
  [[nodiscard]] ShootingSolver<OcpT>& solver() noexcept {
    return rti_ ? static_cast<ShootingSolver<OcpT>&>(*rti_) : *sqp_;
  }
  [[nodiscard]] const ShootingSolver<OcpT>& solver() const noexcept {
    return rti_ ? static_cast<const ShootingSolver<OcpT>&>(*rti_) : *sqp_;
  }
  /// The real-time iteration, when one RTI is flown per step (null otherwise).
  [[nodiscard]] RtiSolver<OcpT>* rti() noexcept { return rti_ ? &*rti_ : nullptr; }
  /// The SQP, when more than one iteration is allowed per step (null otherwise).
  [[nodiscard]] SqpSolver<OcpT>* sqp() noexcept { return sqp_ ? &*sqp_ : nullptr; }

 private:
  /// The goal (when new), the target and this step's detections into the problem; each setter
  /// validates before it changes anything, and the detections are replaced all at once.
  void apply(const Observation& obs) {
    OcpT& ocp = solver().ocp();
    if (obs.new_goal)
      ocp.template term<NavigationCost>().set_reference(hover_state(obs.goal.position, obs.goal.yaw));
    ocp.set_target(obs.target);
    const int n = static_cast<int>(obs.obstacles.size());
    if (n == ocp.environment().obstacles.size()) {
      for (int i = 0; i < n; ++i) obs.obstacles[static_cast<std::size_t>(i)].validate();  // all or nothing
      for (int i = 0; i < n; ++i) ocp.set_obstacle(i, obs.obstacles[static_cast<std::size_t>(i)]);
    } else {
      ocp.set_obstacles(obs.obstacles);
    }
  }

  std::optional<RtiSolver<OcpT>> rti_;  // exactly one of the two is engaged
  std::optional<SqpSolver<OcpT>> sqp_;
  ControlResult result_{};
};

/// The paper's NMPC of a scenario (compiled once, in libsightline).
[[nodiscard]] std::unique_ptr<Controller> make_paper_controller(const Scenario& s);

}  // namespace sightline
