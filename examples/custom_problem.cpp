// Sightline on a problem that is not the paper's: a planar unicycle drives to a goal around
// two keep-out discs. Everything the paper's problem is made of is generic and composes the
// same way here:
//  - a model (a DynamicsModel: sizes, state and input types, f(x, u) and its Jacobians);
//  - costs from the library on any model (StateTrackingCost, InputTrackingCost) and one
//    written with automatic derivatives (AutoDiffCost): a preferred cruise speed;
//  - a path constraint written by the user (a PathConstraint): one soft row per disc,
//    |p - c|^2 >= (r + margin)^2, with its own slack penalty;
//  - the first plan solved to convergence (SqpSolver) and handed to the real-time-iteration
//    SQP (RtiSolver) as its initial guess; the RTI on Ocp<Model, Terms...> flown in closed
//    loop against the model integrated finely (RK4, 10 sub-steps per control period).
// It prints the flight's metrics and exits non-zero if the goal is missed, a disc is entered
// or a step does not solve. The derivative checker verifies the model and the constraint first.
#include <algorithm>
#include <array>
#include <cmath>
#include <span>
#include <string_view>

#include <fmt/format.h>

#include <sightline/sightline.hpp>

namespace {

using sightline::Matrix;
using sightline::NodeContext;
using sightline::Vector;

/// x = (p_x, p_y, heading, speed), u = (acceleration, turn rate).
struct Unicycle {
  static constexpr int nx = 4, nu = 2;
  using State = Vector<4>;
  using Input = Vector<2>;
  using StateJacobian = Matrix<4, 4>;
  using InputJacobian = Matrix<4, 2>;

  void dynamics(const State& x, const Input& u, State& xdot) const {
    xdot << x[3] * std::cos(x[2]), x[3] * std::sin(x[2]), u[1], u[0];
  }
  void dynamics(const State& x, const Input& u, State& xdot, StateJacobian& A, InputJacobian& B) const {
    dynamics(x, u, xdot);
    A.setZero();
    A(0, 2) = -x[3] * std::sin(x[2]);
    A(0, 3) = std::cos(x[2]);
    A(1, 2) = x[3] * std::cos(x[2]);
    A(1, 3) = std::sin(x[2]);
    B.setZero();
    B(3, 0) = 1.0;
    B(2, 1) = 1.0;
  }
  static Input input_lower_bound() { return Input(-2.0, -1.5); }
  static Input input_upper_bound() { return Input(2.0, 1.5); }
};
static_assert(sightline::DynamicsModel<Unicycle>);

/// r = sqrt(w) (v - v_cruise): keep moving (automatic derivatives; no scene needed).
struct CruiseSpeed {
  static constexpr int nr = 1;
  double speed = 1.0;        ///< v_cruise [m/s]
  double sqrt_weight = 1.0;  ///< sqrt(w) [s/m]
  template <class T>
  void operator()(const NodeContext&, const Eigen::Matrix<T, 4, 1>& x, const Eigen::Matrix<T, 2, 1>&,
                  Eigen::Matrix<T, 1, 1>& r) const {
    r[0] = T(sqrt_weight) * (x[3] - T(speed));
  }
};

/// Keep-out discs, one soft row per disc: |p - c_i|^2 >= (r_i + margin)^2.
class KeepOutDiscs {
 public:
  static constexpr int max_rows = 4, max_slacks = 4, max_two_sided_rows = 0;
  struct Disc {
    double x, y, radius;
  };

  void add(const Disc& d) {
    if (count_ == max_rows) throw sightline::InvalidArgument("KeepOutDiscs.count", "5", "at most 4 discs");
    discs_[static_cast<std::size_t>(count_++)] = d;
  }
  [[nodiscard]] std::span<const Disc> discs() const { return {discs_.data(), static_cast<std::size_t>(count_)}; }
  double margin = 0.3;  ///< clearance kept beyond each radius [m]

  [[nodiscard]] std::string_view name() const { return "keep_out"; }
  [[nodiscard]] const sightline::SlackPenalty& slack_penalty() const { return penalty_; }
  [[nodiscard]] int slacks_in_use() const { return count_; }

  template <class Rows>
  void append_rows(const NodeContext&, const Unicycle::State& x, Rows& rows, int slack_offset, bool jacobian) const {
    for (int i = 0; i < count_; ++i) {
      const Disc& d = discs_[static_cast<std::size_t>(i)];
      const double dx = x[0] - d.x, dy = x[1] - d.y, r = d.radius + margin;
      const int row = rows.add(dx * dx + dy * dy, r * r, sightline::kInf, slack_offset + i);
      if (jacobian) {
        rows.J.row(row).setZero();
        rows.J(row, 0) = 2.0 * dx;
        rows.J(row, 1) = 2.0 * dy;
      }
    }
  }

 private:
  std::array<Disc, max_rows> discs_{};
  int count_ = 0;
  sightline::SlackPenalty penalty_{1e3, 1e2};
};
static_assert(sightline::PathConstraint<KeepOutDiscs, Unicycle>);

using GoalCost = sightline::StateTrackingCost<4, 2>;
using EffortCost = sightline::InputTrackingCost<4, 2>;
using SpeedCost = sightline::AutoDiffCost<CruiseSpeed, Unicycle>;
using UnicycleOcp = sightline::Ocp<Unicycle, GoalCost, EffortCost, SpeedCost, KeepOutDiscs>;

UnicycleOcp make_problem(const Unicycle::State& goal) {
  sightline::OcpSettings<Unicycle> os;
  os.horizon = 20;
  os.dt = 0.15;  // a 3 s horizon
  const Vector<4> q(10.0, 10.0, 0.0, 0.0), qn(200.0, 200.0, 0.0, 1.0);
  GoalCost goal_cost("goal", q.asDiagonal(), qn.asDiagonal());
  EffortCost effort("effort", Vector<2>(0.5, 0.5).asDiagonal(), Unicycle::Input::Zero());
  SpeedCost speed("cruise", CruiseSpeed{}, sightline::TermNodes::stages);
  KeepOutDiscs discs;
  discs.add({2.0, 0.15, 0.5});
  discs.add({4.0, -0.6, 0.5});
  UnicycleOcp ocp(Unicycle{}, {goal_cost, effort, speed, discs}, os);
  ocp.term<GoalCost>().set_reference(goal);
  return ocp;
}

/// The model's and the constraint's Jacobians against central differences.
bool derivatives_ok(const UnicycleOcp& ocp) {
  const Unicycle::State x(1.0, -0.5, 0.7, 0.8);
  const Unicycle::Input u(0.3, -0.2);
  const auto model = sightline::check_model(Unicycle{}, x, u);
  UnicycleOcp::Rows rows;
  ocp.path_rows(3, x, rows, true);
  Matrix<KeepOutDiscs::max_rows, 4> J = Matrix<KeepOutDiscs::max_rows, 4>::Zero();  // rows past count: unused
  J.topRows(rows.count) = rows.J.topRows(rows.count);
  const auto rows_report = sightline::compare_jacobian<KeepOutDiscs::max_rows, 4>(
      [&](const Unicycle::State& xs, Vector<KeepOutDiscs::max_rows>& g) {
        UnicycleOcp::Rows r;
        ocp.path_rows(3, xs, r, false);
        g.setZero();
        for (int i = 0; i < r.count; ++i) g[i] = r.g[static_cast<std::size_t>(i)];
      },
      x, J);
  fmt::print("derivatives: model {}, keep-out rows {}\n", model.to_string(), rows_report.to_string());
  return model.ok(1e-6) && rows_report.ok(1e-6);
}

}  // namespace

int main() {
  const Unicycle::State start(0.0, 0.0, 0.0, 0.0), goal(6.0, 0.0, 0.0, 0.0);
  UnicycleOcp ocp = make_problem(goal);
  if (!derivatives_ok(ocp)) return 1;

  sightline::RtiSettings rs;
  rs.control_period = 0.05;
  // The first plan, to convergence from rest: the RTI then starts on a plan that already
  // goes round the discs instead of one that hovers at the start.
  sightline::SqpSolver<UnicycleOcp> planner(ocp, rs);
  const auto& plan = planner.solve(start);
  if (plan.status != sightline::SolverStatus::solved) {
    fmt::print("the first plan did not converge: {}\n", sightline::to_string(plan.status));
    return 1;
  }
  sightline::RtiSolver<UnicycleOcp> solver(ocp, rs);
  solver.set_initial_guess(planner.states(), planner.inputs());

  // The closed loop: one RTI step per control period, the model integrated finely between.
  const int substeps = 10, steps = 240;  // 12 s
  const sightline::Rk4<Unicycle> plant(sightline::Rk4Settings{substeps});
  Unicycle::State x = start;
  double min_clearance = sightline::kInf, max_step_us = 0.0;
  int not_solved = 0, reached_at = -1;
  for (int step = 0; step < steps; ++step) {
    const auto& summary = solver.feedback(x);
    if (summary.status != sightline::SolverStatus::solved) ++not_solved;
    max_step_us = std::max(max_step_us, summary.timing.total_us);
    Unicycle::State next;
    plant.integrate(Unicycle{}, x, summary.command, rs.control_period, next);
    x = next;
    solver.prepare();
    for (const auto& d : solver.ocp().term<KeepOutDiscs>().discs())
      min_clearance = std::min(min_clearance, std::hypot(x[0] - d.x, x[1] - d.y) - d.radius);
    if (reached_at < 0 && (x.head<2>() - goal.head<2>()).norm() < 0.1 && std::abs(x[3]) < 0.1) reached_at = step;
  }
  const double goal_error = (x.head<2>() - goal.head<2>()).norm();
  const bool ok = reached_at >= 0 && goal_error < 0.1 && min_clearance > 0.0 && not_solved == 0;
  fmt::print(
      "unicycle to ({:.1f}, {:.1f}) around {} discs: {} | first plan in {} SQP iterations, goal reached at {:.2f} s, "
      "final error {:.3f} m, min clearance {:.3f} m, steps not solved {}, slowest step {:.0f} us\n",
      goal[0], goal[1], solver.ocp().term<KeepOutDiscs>().discs().size(), ok ? "ok" : "FAILED", plan.sqp_iterations,
      reached_at < 0 ? -1.0 : (reached_at + 1) * rs.control_period, goal_error, min_clearance, not_solved, max_step_us);
  return ok ? 0 : 1;
}
