#pragma once
// A user's controller with no optimisation at all, for the tests that fly one through the
// closed loop (test_controller) and the soak (test_soak): a position PD with gravity
// compensation, turned into thrust and roll and pitch commands, and a proportional yaw rate.
// It knows nothing of obstacles. With `careful` it keeps the Controller contract the soak
// checks: a non-finite estimate or an invalid detection is refused (invalid_input, hover).
#include <algorithm>
#include <cmath>
#include <numbers>

#include "sightline/sim/controller.hpp"

namespace sightline_test {

class PdController final : public sightline::Controller {
 public:
  using M = sightline::QuadrotorModel;
  int resets = 0, steps = 0;

  explicit PdController(bool careful = false) : careful_(careful) {}

  void reset(const sightline::Observation&) override { ++resets; }
  const sightline::ControlResult& step(const sightline::Observation& o) override {
    using namespace sightline;
    ++steps;
    if (careful_ && !acceptable(o)) {
      out_.command = M::Input(kGravity, 0.0, 0.0, 0.0);
      out_.status = SolverStatus::invalid_input;
      out_.source = CommandSource::hover;
      return out_;
    }
    const M::State& x = o.state;
    Vector3 a = 1.2 * (o.goal.position - x.segment<3>(M::kPx)) - 1.8 * x.segment<3>(M::kVx);
    if (const double h = a.head<2>().norm(); h > 3.0) a.head<2>() *= 3.0 / h;
    a.z() = std::clamp(a.z(), -4.0, 4.0) + kGravity;
    const double yaw = x[M::kYaw], cy = std::cos(yaw), sy = std::sin(yaw);
    const double ax = cy * a.x() + sy * a.y(), ay = -sy * a.x() + cy * a.y();
    const double yaw_error = std::remainder(o.goal.yaw - yaw, 2.0 * std::numbers::pi);
    out_.command << std::clamp(a.norm(), 5.0, 20.0), std::clamp(std::atan2(-ay, std::hypot(ax, a.z())), -0.45, 0.45),
        std::clamp(std::atan2(ax, a.z()), -0.45, 0.45), std::clamp(1.5 * yaw_error, -1.0, 1.0);
    out_.status = SolverStatus::solved;
    out_.source = CommandSource::optimal;
    return out_;
  }

 private:
  static bool acceptable(const sightline::Observation& o) {
    if (!o.state.allFinite() || !o.target.allFinite()) return false;
    for (const sightline::Obstacle& b : o.obstacles)
      if (!b.is_valid()) return false;
    return true;
  }

  bool careful_;
  sightline::ControlResult out_{};
};

}  // namespace sightline_test
