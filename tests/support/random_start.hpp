#pragma once
// The solver's random test set (docs/solver.md, section 5b): the paper's default problem
// from starts a flight can hand it. The goal is the default scenario's, level at
// goal_facing_target((0, 0), (10, 0, 1), 0.21); the vehicle starts up to 3 m away from it,
// its heading off the target's bearing by any angle in [0, pi] (either side), moving at up to
// 2 m/s in any direction, tilted by up to 0.3 rad in roll and pitch, with 0-5 boxes between
// it and the goal, every other one moving at up to 1 m/s. The same seed gives the same
// instance; no box contains the start (the hard distance rows hold at x_0).
#include <cmath>
#include <numbers>
#include <random>

#include "sightline/ocp/paper_problem.hpp"

namespace sightline_test {

struct RandomStart {
  sightline::PaperOcp ocp = sightline::make_paper_ocp();
  sightline::QuadrotorModel::State x0;
  double heading_offset = 0.0;  ///< |start yaw - bearing of the target| [rad], in [0, pi]
  int obstacles = 0;             ///< boxes placed (a box that found no place clear of the start is left out)
};

/// The default scenario's goal: level at (0, 0), facing the target at (10, 0, 1), with the
/// target on the camera's axis pitched down by 0.21 rad (sim/scenario.hpp, goal_facing_target).
inline sightline::QuadrotorModel::State random_start_goal() {
  using namespace sightline;
  const Vector3 target(10.0, 0.0, 1.0);
  return hover_state(Vector3(0.0, 0.0, target.z() + target.head<2>().norm() * std::tan(0.21)), 0.0);
}

inline RandomStart random_start(unsigned seed, const sightline::PaperProblemSettings& ps = {}) {
  using namespace sightline;
  std::mt19937 rng(seed);
  auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  RandomStart in{make_paper_ocp(ps), {}, 0.0, 0};
  const Vector3 target(10.0, 0.0, 1.0);
  const QuadrotorModel::State goal = random_start_goal();
  in.ocp.term<NavigationCost>().set_reference(goal);
  in.ocp.set_target(target);
  const Vector3 p0 = goal.head<3>() + Vector3(uni(-3.0, 3.0), uni(-3.0, 3.0), uni(-0.8, 0.8));
  in.heading_offset = uni(0.0, std::numbers::pi);
  const double side = uni(0.0, 1.0) < 0.5 ? -1.0 : 1.0;
  const double bearing = std::atan2(target.y() - p0.y(), target.x() - p0.x());
  // Velocity: uniform in the ball of radius 2 m/s.
  Vector3 v;
  do v = Vector3(uni(-1.0, 1.0), uni(-1.0, 1.0), uni(-1.0, 1.0));
  while (v.squaredNorm() > 1.0);
  in.x0 = hover_state(p0, bearing + side * in.heading_offset);
  in.x0.segment<3>(3) = 2.0 * v;
  in.x0[6] = uni(-0.3, 0.3);
  in.x0[7] = uni(-0.3, 0.3);
  const int boxes = static_cast<int>(uni(0.0, 6.0));
  for (int i = 0; i < boxes; ++i) {
    Obstacle o;
    o.size = Vector3(uni(0.2, 1.0), uni(0.2, 1.0), uni(0.3, 1.5));
    if (i % 2 == 1) o.velocity = Vector3(uni(-1.0, 1.0), uni(-1.0, 1.0), 0.0);
    for (int attempt = 0; attempt < 50; ++attempt) {
      const double f = uni(0.2, 0.8);
      o.position = p0 + f * (goal.head<3>() - p0) + Vector3(uni(-0.6, 0.6), uni(-0.6, 0.6), uni(-0.3, 0.3));
      // Outside the box's ellipsoid with room to spare (d' W d >= 2 d_min at the start).
      Environment one;
      one.obstacles.push_back(o);
      ObstacleDistance::Values g;
      ObstacleDistance::distances(NodeContext{}, one, in.x0, g);
      if (g[0] >= o.d_min) {
        in.ocp.add_obstacle(o);
        break;
      }
    }
  }
  in.obstacles = in.ocp.environment().obstacles.size();
  return in;
}

}  // namespace sightline_test
