#pragma once
// How well the vehicle flies what the NMPC plans: at every control step the controller's
// planned position `lookahead` ahead (Controller::planned_position), against the vehicle's true
// position that much later. The model's mismatch with the plant shows here first: a model
// whose attitude responds faster than the plant's plans turns the vehicle cannot fly, and the
// flown path lags the plan. Tool: examples/plan_tracking.cpp; figures: docs/experiments.md.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <optional>
#include <vector>

#include <fmt/format.h>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"
#include "sightline/sim/controller.hpp"
#include "sightline/sim/flight.hpp"

namespace sightline {

/// The tracking error of one flight (or of several, merged).
struct PlanTrackingStats {
  long long samples = 0;      ///< [-] steps compared (each a plan `lookahead` old)
  double sum_squared = 0.0;   ///< [m^2] sum of the squared errors
  double sum = 0.0;           ///< [m] sum of the errors
  double max = 0.0;           ///< [m] largest error

  [[nodiscard]] double rms() const { return samples > 0 ? std::sqrt(sum_squared / static_cast<double>(samples)) : 0.0; }
  [[nodiscard]] double mean() const { return samples > 0 ? sum / static_cast<double>(samples) : 0.0; }
  void add(double error) {
    ++samples;
    sum_squared += error * error;
    sum += error;
    max = std::max(max, error);
  }
  void merge(const PlanTrackingStats& o) {
    samples += o.samples;
    sum_squared += o.sum_squared;
    sum += o.sum;
    max = std::max(max, o.max);
  }
};

/// Observes a flight: after each control step it keeps the controller's planned position
/// `lookahead` ahead, and compares the one kept `lookahead` earlier with the step's true
/// position. A step without a plan (planned_position() empty), or whose goal is not the one the
/// plan was made for (the lookahead after a new goal: the old plan hovered, the vehicle left),
/// is not compared. The ring of plans is sized at construction; on_step() does not allocate.
class PlanTracker final : public FlightObserver {
 public:
  /// `controller` must outlive the flight; `lookahead` [s] must be a positive multiple of
  /// `control_period` [s] (InvalidArgument naming the field otherwise).
  PlanTracker(const Controller& controller, double lookahead, double control_period) : controller_(&controller) {
    check::positive("PlanTracker.lookahead", lookahead);
    check::positive("PlanTracker.control_period", control_period);
    const double steps = lookahead / control_period;
    if (std::abs(steps - std::round(steps)) > 1e-9 * steps || std::round(steps) < 1.0)
      throw InvalidArgument("PlanTracker.lookahead", fmt::format("{}", lookahead),
                            fmt::format("must be a positive multiple of the control period {}", control_period));
    lookahead_ = lookahead;
    ring_.assign(static_cast<std::size_t>(std::lround(steps)), Plan{});
  }

  void on_step(const StepRecord& step) override {
    Plan& slot = ring_[next_];
    if (slot.position && slot.goal == step.goal) stats_.add((step.position - *slot.position).norm());
    slot.position = controller_->planned_position(lookahead_);
    slot.goal = step.goal;
    next_ = (next_ + 1) % ring_.size();
  }

  [[nodiscard]] const PlanTrackingStats& stats() const noexcept { return stats_; }

 private:
  struct Plan {
    std::optional<Vector3> position;  // [m] the planned position lookahead ahead
    int goal = -1;                    // the goal it was planned for
  };
  const Controller* controller_;
  double lookahead_ = 0.0;
  std::vector<Plan> ring_;  // the plans of the last lookahead / period steps
  std::size_t next_ = 0;                      // the oldest: the plan made lookahead ago
  PlanTrackingStats stats_{};
};

}  // namespace sightline
