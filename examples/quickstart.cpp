// Quick start: the paper's problem (navigation, action, perception, avoidance) with a target
// and three obstacles, flying the NMPC's own model from hover to a goal at 100 Hz with one
// real-time iteration per step. Prints a per-second summary.
#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include <sightline/sightline.hpp>

int main() {
  using namespace sightline;
  using M = QuadrotorModel;

  PaperOcp ocp = make_paper_ocp();  // N = 10, dt = 0.2 s, the reference's weights and bounds
  const Vector3 target(10.0, 0.0, 1.0);
  ocp.set_target(target);
  // The goal faces the target and sits where the pitched-down camera centres it.
  Vector3 goal(4.0, 0.5, 0.0);
  goal.z() = target.z() + (target - goal).head<2>().norm() * std::tan(0.21);
  ocp.term<NavigationCost>().set_reference(hover_state(goal, std::atan2(target.y() - goal.y(), target.x() - goal.x())));

  // The reference scene's two poles, and a box on the straight path.
  for (const auto& [p, size] : {std::pair{Vector3(1.0, 0.45, 2.0), Vector3(0.15, 0.15, 4.0)},
                                std::pair{Vector3(2.0, -0.45, 2.0), Vector3(0.15, 0.15, 4.0)},
                                std::pair{Vector3(3.0, 0.3, 1.6), Vector3(0.2, 0.2, 0.2)}}) {
    Obstacle o;
    o.position = p;
    o.size = size;
    ocp.add_obstacle(o);
  }

  RtiSettings rs;
  rs.control_period = 0.01;  // 100 Hz: the warm start advances by 0.05 nodes a step
  RtiSolver<PaperOcp> solver(ocp, rs);

  const M model;
  const Rk4<M> plant;  // the model itself as the plant; sightline_fly uses the rigid-body plant
  M::State x = hover_state(Vector3(0.0, 0.0, 1.0));
  const CameraParams camera;
  fmt::print("Sightline {} quick start: hover at (0, 0, 1) to goal ({:.2f}, {:.2f}, {:.2f}), target at "
             "({:.1f}, {:.1f}, {:.1f}), 3 obstacles, one RTI per 10 ms step\n",
             version(), goal.x(), goal.y(), goal.z(), target.x(), target.y(), target.z());
  fmt::print("{:>4}  {:>22}  {:>12}  {:>10}  {:>13}  {:>8}\n", "t[s]", "position [m]", "nearest [m]",
             "pixel err", "solver [us]", "status");

  std::vector<double> times;
  times.reserve(100);
  int failures = 0;
  double min_clearance = 1e9;
  for (int step = 1; step <= 600; ++step) {
    const auto& s = solver.feedback(x);
    const M::Input u = s.command;
    const double feedback_us = s.timing.total_us;
    const std::string status(to_string(s.status));
    failures += s.status != SolverStatus::solved;
    solver.prepare();
    times.push_back(feedback_us + solver.summary().timing.total_us);
    plant.integrate(model, x, u, 0.01, x);

    const ObstacleSet& obs = solver.ocp().environment().obstacles;
    double nearest = 1e9;
    for (int i = 0; i < obs.size(); ++i) {  // distance to the obstacle's box surface
      const Vector3 d = ((x.head<3>() - obs[i].position).cwiseAbs() - 0.5 * obs[i].size).cwiseMax(0.0);
      nearest = std::min(nearest, d.norm());
    }
    min_clearance = std::min(min_clearance, nearest);
    if (step % 100 == 0) {
      const TargetProjection pr = project_target(camera, x, target, 1.2);
      std::sort(times.begin(), times.end());
      fmt::print("{:4.1f}  ({:6.2f}, {:6.2f}, {:6.2f})  {:12.2f}  {:7.1f} px  {:6.0f} median  {:>8}\n", step * 0.01,
                 x[0], x[1], x[2], nearest, pr.s.norm(), times[times.size() / 2], status);
      times.clear();
    }
  }
  const double miss = (x.head<3>() - goal).norm();
  fmt::print("summary: final distance to goal {:.3f} m, minimum clearance to a box {:.2f} m, {} non-solved steps\n",
             miss, min_clearance, failures);
  return miss < 0.5 && failures == 0 ? 0 : 1;
}
