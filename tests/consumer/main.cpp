// Uses an installed Sightline through its umbrella header: one RK4 step of the quadrotor model
// with sensitivities, one perception-cost evaluation, and one real-time iteration of the paper's
// solver (compiled into the installed library: solvers/paper_rti_solver.hpp). Prints
// "consumer ok" when the results are sane; ctest matches that line.
#include <sightline/sightline.hpp>

#include <string>

#include <fmt/format.h>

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

  const bool ok = rti_ok && x_next.allFinite() && A.allFinite() && B.allFinite() && rk_check.ok(1e-6) &&
                  x_next[QuadrotorModel::kPitch] > 0.0 && r.allFinite() && Jx.allFinite() && r.squaredNorm() > 0.0;
  if (!ok) {
    fmt::print("error: unexpected results\n");
    return 1;
  }
  fmt::print("consumer ok\n");
  return 0;
}
