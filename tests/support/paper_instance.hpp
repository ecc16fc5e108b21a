#pragma once
// A random instance of the paper's problem for solver tests: hover at a random start, a goal
// 2.5-4 m ahead (times jump_scale) facing a target, `obstacles` thin posts on the straight path
// so that distance rows are active. The same seed gives the same instance.
#include <cmath>
#include <random>

#include "sightline/ocp/paper_problem.hpp"

namespace sightline_test {

struct PaperInstance {
  sightline::PaperOcp ocp = sightline::make_paper_ocp();
  sightline::QuadrotorModel::State x0;
};

inline PaperInstance paper_instance(unsigned seed, int obstacles, const sightline::PaperProblemSettings& ps = {},
                                    double jump_scale = 1.0) {
  using namespace sightline;
  std::mt19937 rng(seed);
  auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  PaperInstance in{make_paper_ocp(ps), hover_state(Vector3(uni(-0.5, 0.5), uni(-0.5, 0.5), uni(0.8, 1.5)))};
  Vector3 goal = in.x0.head<3>() + jump_scale * Vector3(uni(2.5, 4.0), uni(-1.0, 1.0), 0.0);
  const Vector3 target(10.0, uni(-1.0, 1.0), 1.0);
  // As the reference does, the goal's height puts the target on the pitched-down optical axis.
  goal.z() = target.z() + (target - goal).head<2>().norm() * std::tan(0.21);
  // As the reference does, the goal's yaw faces the target, so the objectives agree at the goal.
  in.ocp.term<NavigationCost>().set_reference(
      hover_state(goal, std::atan2(target.y() - goal.y(), target.x() - goal.x())));
  in.ocp.set_target(target);
  for (int i = 0; i < obstacles; ++i) {
    Obstacle o;
    const double f = (i + 1.0) / (obstacles + 1.0);
    o.position = in.x0.head<3>() + f * (goal - in.x0.head<3>()) + Vector3(0.0, uni(-0.2, 0.2), uni(-0.2, 0.2));
    o.size = Vector3(0.15, 0.15, 0.6);
    in.ocp.add_obstacle(o);
  }
  return in;
}

}  // namespace sightline_test
