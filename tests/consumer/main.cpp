// Uses an installed Sightline through its umbrella header: one RK4 step of the quadrotor model
// with sensitivities, one perception-cost evaluation, and one real-time iteration of the paper's
// solver (compiled into the installed library: solvers/paper_rti_solver.hpp); then a problem
// of its own, a double integrator kept above a floor by a path constraint written here, solved
// by the SQP from the installed headers. Prints "consumer ok" when the results are sane; ctest
// matches that line.
#include <sightline/sightline.hpp>

#include <algorithm>
#include <string>
#include <string_view>

#include <fmt/format.h>

namespace {

/// x = (height, vertical speed), u = acceleration.
struct Lift {
  static constexpr int nx = 2, nu = 1;
  using State = sightline::Vector<2>;
  using Input = sightline::Vector<1>;
  using StateJacobian = sightline::Matrix<2, 2>;
  using InputJacobian = sightline::Matrix<2, 1>;
  void dynamics(const State& x, const Input& u, State& xd) const { xd << x[1], u[0]; }
  void dynamics(const State& x, const Input& u, State& xd, StateJacobian& A, InputJacobian& B) const {
    dynamics(x, u, xd);
    A << 0.0, 1.0, 0.0, 0.0;
    B << 0.0, 1.0;
  }
};

/// height >= 0.5, hard.
struct Floor {
  static constexpr int max_rows = 1, max_slacks = 0, max_two_sided_rows = 0;
  sightline::SlackPenalty penalty{};
  std::string_view name() const { return "floor"; }
  const sightline::SlackPenalty& slack_penalty() const { return penalty; }
  int slacks_in_use() const { return 0; }
  template <class Rows>
  void append_rows(const sightline::NodeContext&, const Lift::State& x, Rows& rows, int, bool jacobian) const {
    const int r = rows.add(x[0], 0.5, sightline::kInf, -1);
    if (jacobian) rows.J.row(r) << 1.0, 0.0;
  }
};

/// Solves "go to height 0 from 2 m" with the floor at 0.5 m: returns the lowest planned height.
double lowest_planned_height(bool& solved) {
  using Goal = sightline::StateTrackingCost<2, 1>;
  using Effort = sightline::InputTrackingCost<2, 1>;
  using LiftOcp = sightline::Ocp<Lift, Goal, Effort, Floor>;
  LiftOcp ocp(Lift{},
              {Goal("goal", sightline::Vector<2>(10.0, 1.0).asDiagonal(), sightline::Vector<2>(10.0, 1.0).asDiagonal()),
               Effort("effort", sightline::Matrix<1, 1>::Identity(), sightline::Vector<1>::Zero()), Floor{}});
  sightline::SqpSolver<LiftOcp> sqp(ocp);
  const auto& s = sqp.solve(Lift::State(2.0, 0.0));
  solved = s.status == sightline::SolverStatus::solved;
  double lowest = 1e9;
  for (const auto& x : sqp.states()) lowest = std::min(lowest, x[0]);
  return lowest;
}

}  // namespace

int main() {
  using sightline::QuadrotorModel;
  const std::string expected_version = fmt::format("{}.{}.{}", SIGHTLINE_VERSION_MAJOR, SIGHTLINE_VERSION_MINOR,
                                                   SIGHTLINE_VERSION_PATCH);
  fmt::print("Sightline {} (headers {}, Ipopt {})\n", sightline::version(), expected_version,
             SIGHTLINE_HAS_IPOPT ? "on" : "off");
  if (sightline::version() != expected_version) {
    fmt::print("error: the library and its installed config.hpp disagree on the version\n");
    return 1;
  }

  const QuadrotorModel model;
  const sightline::Rk4<QuadrotorModel> rk4;
  QuadrotorModel::State x = QuadrotorModel::State::Zero();
  x[QuadrotorModel::kPz] = 1.0;
  QuadrotorModel::Input u = model.hover_input();
  u[QuadrotorModel::kPitchCmd] = 0.1;  // tilt forward a little
  QuadrotorModel::State x_next;
  QuadrotorModel::StateJacobian A;
  QuadrotorModel::InputJacobian B;
  rk4.integrate(model, x, u, 0.2, x_next, A, B);
  fmt::print("RK4 step (dt 0.2 s): p = ({:.4f}, {:.4f}, {:.4f}), pitch = {:.4f}, |A| = {:.4f}, |B| = {:.4f}\n",
             x_next[QuadrotorModel::kPx], x_next[QuadrotorModel::kPy], x_next[QuadrotorModel::kPz],
             x_next[QuadrotorModel::kPitch], A.norm(), B.norm());
  const auto rk_check = sightline::check_integrator(model, rk4, x, u, 0.2);
  fmt::print("RK4 sensitivities vs finite differences: {}\n", rk_check.to_string());

  const sightline::PerceptionCost perception;
  sightline::Environment env;  // target at the reference's AprilTag, (10, 0, 1) m
  sightline::PerceptionCost::Residual r;
  sightline::PerceptionCost::JacobianX Jx;
  sightline::PerceptionCost::JacobianU Ju;
  perception.evaluate({1, 0.2, false}, env, x_next, u, r, &Jx, &Ju);
  fmt::print("perception residual r = ({:.4f}, {:.4f}), c_p = {:.4f}\n", r[0], r[1], r.squaredNorm());

  sightline::RtiSolver<sightline::PaperOcp> solver(sightline::make_paper_ocp());
  const auto& step = solver.feedback(sightline::hover_state({0.0, 0.0, 1.0}));
  const bool rti_ok = step.status == sightline::SolverStatus::solved && step.command.allFinite();
  fmt::print("RTI step from hover: {}, thrust {:.4f}\n", sightline::to_string(step.status),
             step.command[QuadrotorModel::kThrust]);

  bool custom_solved = false;
  const double lowest = lowest_planned_height(custom_solved);
  fmt::print("custom problem (double integrator over a floor at 0.5 m): {}, lowest planned height {:.4f} m\n",
             custom_solved ? "solved" : "not solved", lowest);

  const bool ok = custom_solved && lowest > 0.5 - 1e-6 && lowest < 0.5 + 1e-3 && rti_ok && x_next.allFinite() && A.allFinite() && B.allFinite() && rk_check.ok(1e-6) &&
                  x_next[QuadrotorModel::kPitch] > 0.0 && r.allFinite() && Jx.allFinite() && r.squaredNorm() > 0.0;
  if (!ok) {
    fmt::print("error: unexpected results\n");
    return 1;
  }
  fmt::print("consumer ok\n");
  return 0;
}
