#pragma once
// What the controller knows of the world: the target of interest and the obstacles, with the
// safety-ellipsoid shaping of the paper's Fig. 4 (see docs/math.md, "Ellipsoid shaping").

#include <array>
#include <cmath>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"

namespace sightline {

/// One obstacle as detected: a box of full extents `size` (world axes) with a centre estimate.
struct Obstacle {
  Vector3 position = Vector3::Zero();           ///< centre o_WO at detection time [m]
  Vector3 velocity = Vector3::Zero();           ///< estimated velocity v [m/s] (constant over the horizon)
  Vector3 size = Vector3::Constant(0.2);        ///< full extents gamma along world x, y, z [m]
  double uncertainty = 0.0;                     ///< position standard deviation epsilon [m]
  double d_min = 1.0;                           ///< bound d' W d >= d_min [-] (1 = the ellipsoid's surface)
  double weight = 5.0;                          ///< weight of the inverse-ellipsoid cost term [-]

  /// True when every field is in its domain (cheap, allocation-free).
  [[nodiscard]] bool is_valid() const noexcept {
    return position.allFinite() && velocity.allFinite() && size.allFinite() && (size.array() > 0.0).all() &&
           std::isfinite(uncertainty) && uncertainty >= 0.0 && std::isfinite(d_min) && d_min > 0.0 &&
           std::isfinite(weight) && weight >= 0.0;
  }
  /// Throws InvalidArgument naming `field`.member and the value.
  void validate(std::string_view field = "Obstacle") const {
    if (is_valid()) return;
    check::finite(fmt::format("{}.position", field), position);
    check::finite(fmt::format("{}.velocity", field), velocity);
    check::positive(fmt::format("{}.size", field), size);
    check::non_negative(fmt::format("{}.uncertainty", field), uncertainty);
    check::positive(fmt::format("{}.d_min", field), d_min);
    check::non_negative(fmt::format("{}.weight", field), weight);
  }
};

/// How an obstacle's size, velocity and uncertainty shape its ellipsoid W = diag(1/a_j^2):
///   a_j = box_scale * gamma_j / 2 + body_radius + uncertainty_gain * epsilon + velocity_time * |v_j|.
struct EllipsoidShaping {
  double box_scale = 1.7320508075688772;  ///< sqrt(3): the ellipsoid through the box's corners [-]
  double body_radius = 0.32;              ///< vehicle radius added to every semi-axis [m]
  /// The vertical semi-axis gets body_aspect * body_radius instead [-]: 1 a sphere; a flat
  /// vehicle (the firefly: 0.63 m across, 0.16 m tall) less.
  double body_aspect = 1.0;
  double uncertainty_gain = 3.0;          ///< standard deviations of position uncertainty added [-]
  double velocity_time = 0.5;             ///< stretch along the motion per unit speed [s]

  void validate() const {
    check::positive("EllipsoidShaping.box_scale", box_scale);
    check::non_negative("EllipsoidShaping.body_radius", body_radius);
    check::non_negative("EllipsoidShaping.body_aspect", body_aspect);
    check::non_negative("EllipsoidShaping.uncertainty_gain", uncertainty_gain);
    check::non_negative("EllipsoidShaping.velocity_time", velocity_time);
  }

  [[nodiscard]] Vector3 semi_axes(const Obstacle& o) const {
    const Eigen::Array3d body(body_radius, body_radius, body_aspect * body_radius);
    return (0.5 * box_scale * o.size.array() + body + uncertainty_gain * o.uncertainty +
            velocity_time * o.velocity.array().abs())
        .matrix();
  }
  /// Diagonal of W_i.
  [[nodiscard]] Vector3 weights(const Obstacle& o) const { return semi_axes(o).cwiseInverse().cwiseAbs2(); }
};

/// Up to kMaxObstacles obstacles; the active count changes at run time without allocation.
/// Each slot caches its ellipsoid weights, so evaluating W_i costs nothing in the hot loop.
class ObstacleSet {
 public:
  static constexpr int capacity = kMaxObstacles;

  explicit ObstacleSet(const EllipsoidShaping& shaping = {}) : shaping_(shaping) { shaping_.validate(); }

  [[nodiscard]] int size() const noexcept { return count_; }
  [[nodiscard]] const Obstacle& operator[](int i) const { return items_[static_cast<std::size_t>(i)]; }
  [[nodiscard]] const Vector3& weights(int i) const { return w_[static_cast<std::size_t>(i)]; }
  [[nodiscard]] const EllipsoidShaping& shaping() const noexcept { return shaping_; }

  /// Constant-velocity prediction of obstacle i's centre at time t after detection.
  [[nodiscard]] Vector3 predicted_position(int i, double t) const {
    const Obstacle& o = (*this)[i];
    return o.position + t * o.velocity;
  }

  void clear() noexcept { count_ = 0; }
  /// Validates, then sets slot i (i <= size(); i == size() appends).
  void set(int i, const Obstacle& o) {
    if (i < 0 || i > count_ || i >= capacity)
      throw InvalidArgument("ObstacleSet.index", fmt::format("{}", i),
                            fmt::format("must lie in [0, {}] (size {}, capacity {})",
                                        std::min(count_, capacity - 1), count_, capacity));
    if (!o.is_valid()) o.validate(fmt::format("obstacles[{}]", i));  // formats only to throw
    items_[static_cast<std::size_t>(i)] = o;
    w_[static_cast<std::size_t>(i)] = shaping_.weights(o);
    if (i == count_) ++count_;
  }
  void push_back(const Obstacle& o) {
    check::at_most("ObstacleSet.size", count_ + 1, capacity);
    set(count_, o);
  }
  void set_shaping(const EllipsoidShaping& s) {
    s.validate();
    shaping_ = s;
    for (int i = 0; i < count_; ++i) w_[static_cast<std::size_t>(i)] = shaping_.weights(items_[static_cast<std::size_t>(i)]);
  }

 private:
  EllipsoidShaping shaping_;
  std::array<Obstacle, capacity> items_{};
  std::array<Vector3, capacity> w_{};
  int count_ = 0;
};

/// Everything outside the vehicle that the costs and constraints read.
struct Environment {
  Vector3 target{10.0, 0.0, 1.0};  ///< target of interest p_WL [m] (the reference's AprilTag)
  ObstacleSet obstacles;
};

/// Where in the horizon a term is evaluated.
struct NodeContext {
  int k = 0;              ///< node index, 0..N
  double t = 0.0;         ///< time of node k from the start of the horizon [s]
  bool terminal = false;  ///< true at node N (no input)
  double dt = 0.0;        ///< shooting interval [s] (the swept obstacle rows look back over it)
};

}  // namespace sightline
