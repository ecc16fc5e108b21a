#pragma once
// The vehicle's collision body, the failure test of the flights: either a sphere about the
// centre of mass (the first version's, and an option) or the RotorS firefly's own collision
// model, which the paper's Gazebo flights were judged by (rotors_description firefly.xacro and
// multirotor_base.xacro): a central box 0.1 x 0.1 x 0.16 m and six rotor discs of radius 0.1 m
// (cylinders 0.005 m thick) whose hubs sit 0.215 m from the centre at azimuths 30 + 60 i deg,
// 0.037 m above it. That body is flat, about 0.63 m across and 0.16 m tall, and it is rotated
// by the true attitude. Clearances are from the body's surface to a box's (axis-aligned) or to
// the ground plane, 0 on contact (the sphere's can be negative: its centre's distance less the
// radius). docs/plant.md, "Collision body".
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string_view>

#include <fmt/format.h>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"

namespace sightline {

enum class BodyShape {
  sphere,   ///< a sphere of CollisionBody::radius about the centre of mass
  firefly,  ///< the RotorS firefly's collision model, rotated by the attitude
};

[[nodiscard]] constexpr std::string_view to_string(BodyShape s) noexcept {
  switch (s) {
    case BodyShape::sphere: return "sphere";
    case BodyShape::firefly: return "firefly";
  }
  return "unknown";
}

/// The firefly's collision model in the body frame (x forward, z up, origin at the centre of
/// mass), as rotors_description gives it.
struct FireflyGeometry {
  Vector3 box_size{0.1, 0.1, 0.16};      ///< [m] the central box's edges
  int rotors = 6;
  double arm_length = 0.215;             ///< [m] hub to centre, horizontally
  double rotor0_angle = std::numbers::pi / 6.0;  ///< [rad] azimuth of rotor 0; the others every 2 pi / rotors
  double rotor_height = 0.037;           ///< [m] hub above the centre
  double rotor_radius = 0.1;             ///< [m]
  double rotor_thickness = 0.005;        ///< [m] the disc's cylinder length

  /// The farthest point of the body from its centre [m].
  [[nodiscard]] double bounding_radius() const {
    const double top = std::hypot(arm_length + rotor_radius, rotor_height + 0.5 * rotor_thickness);
    return std::max(top, 0.5 * box_size.norm());
  }
};

/// Distance between two convex sets A and B by alternating projections (von Neumann): from a
/// point x of A, b = P_B(x), x = P_A(b). |x - b| never grows and converges to the distance, so
/// it is an upper bound; the plane through b normal to n = (x - b) / |x - b| gives a lower one,
/// min_A n.x - max_B n.y (min_a, max_b: the sets' support functions). Stops when the two are
/// within `tol` (or |x - b| is, a contact), and after `max_iterations` returns the lower bound
/// (at least 0): an unfinished figure errs towards a contact, never away from one.
template <class ProjectA, class ProjectB, class MinA, class MaxB>
[[nodiscard]] double convex_distance(Vector3 x, ProjectA&& project_a, ProjectB&& project_b, MinA&& min_a,
                                     MaxB&& max_b, double tol = 1e-9, int max_iterations = 1000) {
  double lower = 0.0;
  for (int i = 0; i < max_iterations; ++i) {
    const Vector3 b = project_b(x);
    x = project_a(b);
    const Vector3 gap = x - b;
    const double upper = gap.norm();
    if (upper < tol) return upper;
    const Vector3 n = gap / upper;
    lower = std::max(lower, min_a(n) - max_b(n));
    if (upper - lower <= tol) return upper;
  }
  return lower;
}

/// The point of an axis-aligned box (centre, edges) nearest p.
[[nodiscard]] inline Vector3 project_to_box(const Vector3& center, const Vector3& size, const Vector3& p) {
  const Vector3 h = 0.5 * size;
  return center + (p - center).cwiseMax(-h).cwiseMin(h);
}

struct CollisionBody {
  BodyShape shape = BodyShape::firefly;
  double radius = 0.32;  ///< [m] the sphere's (shape sphere)
  FireflyGeometry firefly{};

  void validate(std::string_view prefix = "CollisionBody") const {
    check::positive(fmt::format("{}.radius", prefix), radius);
    if (shape != BodyShape::sphere && shape != BodyShape::firefly)
      throw InvalidArgument(fmt::format("{}.shape", prefix), fmt::format("{}", static_cast<int>(shape)),
                            "must be sphere or firefly");
    const FireflyGeometry& g = firefly;
    for (int i = 0; i < 3; ++i) check::positive(fmt::format("{}.firefly.box_size[{}]", prefix, i), g.box_size[i]);
    if (g.rotors < 1 || g.rotors > kMaxRotors)
      throw InvalidArgument(fmt::format("{}.firefly.rotors", prefix), fmt::format("{}", g.rotors),
                            fmt::format("must lie in [1, {}]", kMaxRotors));
    check::non_negative(fmt::format("{}.firefly.arm_length", prefix), g.arm_length);
    check::finite(fmt::format("{}.firefly.rotor0_angle", prefix), g.rotor0_angle);
    check::finite(fmt::format("{}.firefly.rotor_height", prefix), g.rotor_height);
    check::positive(fmt::format("{}.firefly.rotor_radius", prefix), g.rotor_radius);
    check::positive(fmt::format("{}.firefly.rotor_thickness", prefix), g.rotor_thickness);
  }
  static constexpr int kMaxRotors = 15;

  /// The farthest point of the body from the centre of mass [m].
  [[nodiscard]] double bounding_radius() const {
    return shape == BodyShape::sphere ? radius : firefly.bounding_radius();
  }

  /// Clearance of the body at position p with attitude R (body to world) from an axis-aligned
  /// box [m]: 0 on contact (negative for the sphere when inside it).
  [[nodiscard]] double box_clearance(const Vector3& p, const Matrix3& R, const Vector3& center,
                                     const Vector3& size) const {
    const auto to_box = [&](const Vector3& y) { return project_to_box(center, size, y); };
    if (shape == BodyShape::sphere) return (p - to_box(p)).norm() - radius;
    const Vector3 hb = 0.5 * size;
    const auto box_max = [&](const Vector3& n) { return n.dot(center) + n.cwiseAbs().dot(hb); };
    // Each part's centre gives an upper bound (it is a point of the part) and, less the part's
    // own bounding radius, a lower bound; only parts whose lower bound beats the best upper
    // bound are solved.
    const FireflyGeometry& g = firefly;
    const Vector3 h = 0.5 * g.box_size;
    const Vector3 n = R.col(2);
    const double t = 0.5 * g.rotor_thickness;
    std::array<Vector3, kMaxRotors + 1> centers{};
    const int parts = 1 + std::clamp(g.rotors, 0, kMaxRotors);
    centers[0] = p;
    for (int i = 1; i < parts; ++i) {
      const double a = g.rotor0_angle + 2.0 * std::numbers::pi * (i - 1) / g.rotors;
      centers[static_cast<std::size_t>(i)] =
          p + R * Vector3(g.arm_length * std::cos(a), g.arm_length * std::sin(a), g.rotor_height);
    }
    std::array<double, kMaxRotors + 1> upper{};
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < parts; ++i) {
      const Vector3& c = centers[static_cast<std::size_t>(i)];
      upper[static_cast<std::size_t>(i)] = (c - to_box(c)).norm();
      best = std::min(best, upper[static_cast<std::size_t>(i)]);
    }
    const double box_reach = h.norm(), rotor_reach = std::hypot(g.rotor_radius, t);
    for (int i = 0; i < parts; ++i) {
      const Vector3& c = centers[static_cast<std::size_t>(i)];
      if (upper[static_cast<std::size_t>(i)] - (i == 0 ? box_reach : rotor_reach) >= best) continue;
      double d;
      if (i == 0) {
        d = convex_distance(
            c, [&](const Vector3& y) { return Vector3(c + R * (R.transpose() * (y - c)).cwiseMax(-h).cwiseMin(h)); },
            to_box, [&](const Vector3& m) { return m.dot(c) - (R.transpose() * m).cwiseAbs().dot(h); }, box_max);
      } else {
        d = convex_distance(
            c,
            [&](const Vector3& y) {
              const Vector3 v = y - c;
              const double along = v.dot(n);
              Vector3 w = v - along * n;
              const double wn = w.norm();
              if (wn > g.rotor_radius) w *= g.rotor_radius / wn;
              return Vector3(c + std::clamp(along, -t, t) * n + w);
            },
            to_box,
            [&](const Vector3& m) {
              const double mn = m.dot(n);
              return m.dot(c) - g.rotor_radius * std::sqrt(std::max(0.0, 1.0 - mn * mn)) - t * std::abs(mn);
            },
            box_max);
      }
      best = std::min(best, d);
    }
    return best;
  }

  /// Height of the body's lowest point above the ground plane z = ground [m].
  [[nodiscard]] double ground_clearance(const Vector3& p, const Matrix3& R, double ground = 0.0) const {
    if (shape == BodyShape::sphere) return p.z() - radius - ground;
    const FireflyGeometry& g = firefly;
    // The lowest point of a box is its centre less sum_j |R_zj| h_j; of a disc with axis n its
    // centre less r sqrt(1 - n_z^2) + t |n_z|.
    const Vector3 h = 0.5 * g.box_size;
    double low = p.z() - R.row(2).cwiseAbs().dot(h);
    const double nz = R(2, 2), t = 0.5 * g.rotor_thickness;
    const double disc_drop = g.rotor_radius * std::sqrt(std::max(0.0, 1.0 - nz * nz)) + t * std::abs(nz);
    for (int i = 0; i < g.rotors; ++i) {
      const double a = g.rotor0_angle + 2.0 * std::numbers::pi * i / g.rotors;
      const Vector3 c = p + R * Vector3(g.arm_length * std::cos(a), g.arm_length * std::sin(a), g.rotor_height);
      low = std::min(low, c.z() - disc_drop);
    }
    return low - ground;
  }
};

}  // namespace sightline
