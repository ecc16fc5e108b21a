// The collision body (sim/collision_body.hpp): the sphere's clearances are its centre's distance
// less the radius; the firefly's agree with the body's extents where they are known by hand,
// and with a dense sampling of its surface at random poses and boxes.
#include <gtest/gtest.h>

#include <random>

#include "sightline/sim/collision_body.hpp"
#include "sightline/sim/metrics.hpp"
#include "sightline/sim/multirotor_plant.hpp"

namespace sightline {
namespace {

Matrix3 attitude(double roll, double pitch, double yaw) {
  return quaternion_from_euler_zyx(roll, pitch, yaw).toRotationMatrix();
}

CollisionBody firefly() { return CollisionBody{}; }

// Points of the firefly's surface, about `step` apart: the central box's faces and each rotor
// cylinder's two faces and rim, in the world for pose (p, R).
std::vector<Vector3> surface_samples(const CollisionBody& b, const Vector3& p, const Matrix3& R, double step) {
  const FireflyGeometry& g = b.firefly;
  std::vector<Vector3> out;
  const Vector3 h = 0.5 * g.box_size;
  for (int axis = 0; axis < 3; ++axis)
    for (double side : {-1.0, 1.0}) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (double a = -h[u]; a <= h[u] + 1e-12; a += step)
        for (double c = -h[v]; c <= h[v] + 1e-12; c += step) {
          Vector3 q;
          q[axis] = side * h[axis];
          q[u] = a;
          q[v] = c;
          out.push_back(p + R * q);
        }
    }
  const double t = 0.5 * g.rotor_thickness;
  for (int i = 0; i < g.rotors; ++i) {
    const double az = g.rotor0_angle + 2.0 * std::numbers::pi * i / g.rotors;
    const Vector3 c(g.arm_length * std::cos(az), g.arm_length * std::sin(az), g.rotor_height);
    for (double r = 0.0; r <= g.rotor_radius + 1e-12; r += step) {
      const int n = std::max(1, static_cast<int>(std::ceil(2.0 * std::numbers::pi * r / step)));
      for (int k = 0; k < n; ++k) {
        const double phi = 2.0 * std::numbers::pi * k / n;
        for (double z : {-t, t}) out.push_back(p + R * (c + Vector3(r * std::cos(phi), r * std::sin(phi), z)));
      }
    }
  }
  return out;
}

double sampled_clearance(const std::vector<Vector3>& pts, const Vector3& center, const Vector3& size) {
  double d = kNoObstacle;
  for (const Vector3& q : pts) d = std::min(d, (q - project_to_box(center, size, q)).norm());
  return d;
}

TEST(CollisionBody, SphereIsTheCentreDistanceLessTheRadius) {
  CollisionBody b;
  b.shape = BodyShape::sphere;
  b.radius = 0.32;
  const Vector3 c(1.0, 0.45, 2.0), size(0.15, 0.15, 4.0);
  const Vector3 p(1.0 + 0.075 + 0.5, 0.45, 2.0);
  EXPECT_NEAR(b.box_clearance(p, attitude(0.4, 0.2, 1.0), c, size), 0.5 - 0.32, 1e-15);
  EXPECT_NEAR(b.ground_clearance(Vector3(0, 0, 1.0), Matrix3::Identity()), 0.68, 1e-15);
  EXPECT_EQ(b.bounding_radius(), 0.32);
}

TEST(CollisionBody, FireflyExtentsLevel) {
  const CollisionBody b = firefly();
  const FireflyGeometry& g = b.firefly;
  const Matrix3 I = Matrix3::Identity();
  // The rotors at +-30 deg reach furthest forward: hub x = 0.215 cos 30 deg, plus the radius.
  const double front = g.arm_length * std::cos(std::numbers::pi / 6.0) + g.rotor_radius;
  const Vector3 wall_size(0.2, 4.0, 4.0);
  for (double gap : {0.3, 0.05, 0.001}) {
    const Vector3 wall(front + gap + 0.1, 0.0, 0.0);
    EXPECT_NEAR(b.box_clearance(Vector3::Zero(), I, wall, wall_size), gap, 1e-7) << gap;
  }
  // Sideways the rotor at 90 deg reaches arm + radius.
  EXPECT_NEAR(b.box_clearance(Vector3::Zero(), I, Vector3(0.0, g.arm_length + g.rotor_radius + 0.2 + 0.1, 0.0),
                              Vector3(4.0, 0.2, 4.0)),
              0.2, 1e-7);
  // Up and down the central box reaches furthest: 0.08 m, where the sphere reached 0.32 m.
  const Vector3 slab(4.0, 4.0, 0.1);
  EXPECT_NEAR(b.box_clearance(Vector3::Zero(), I, Vector3(0, 0, 0.08 + 0.1 + 0.05), slab), 0.1, 1e-7);
  EXPECT_NEAR(b.box_clearance(Vector3::Zero(), I, Vector3(0, 0, -0.08 - 0.1 - 0.05), slab), 0.1, 1e-7);
  EXPECT_NEAR(b.ground_clearance(Vector3(0, 0, 1.0), I), 1.0 - 0.08, 1e-15);
  // Touching and overlapping boxes give 0.
  EXPECT_LT(b.box_clearance(Vector3::Zero(), I, Vector3(front + 0.05, 0, 0), Vector3(0.2, 0.2, 0.2)), 1e-9);
  EXPECT_LT(b.box_clearance(Vector3::Zero(), I, Vector3::Zero(), Vector3(0.05, 0.05, 0.05)), 1e-9);
  EXPECT_NEAR(b.bounding_radius(), std::hypot(0.315, 0.0395), 1e-12);
}

TEST(CollisionBody, FireflyTiltedReachesLowerThanLevel) {
  const CollisionBody b = firefly();
  const FireflyGeometry& g = b.firefly;
  // Rolled by 30 deg about x, the rotor at -90 deg (hub y = -0.215) dips lowest: its hub at
  // y sin(roll) + z cos(roll), less the disc's drop r sin(roll) + t cos(roll).
  const double roll = std::numbers::pi / 6.0;
  const Matrix3 R = attitude(roll, 0.0, 0.0);
  const double hub_z = -g.arm_length * std::sin(roll) + g.rotor_height * std::cos(roll);
  const double low = hub_z - g.rotor_radius * std::sin(roll) - 0.5 * g.rotor_thickness * std::cos(roll);
  EXPECT_NEAR(b.ground_clearance(Vector3(0, 0, 1.0), R), 1.0 + low, 1e-12);
  const std::vector<Vector3> pts = surface_samples(b, Vector3(0, 0, 1.0), R, 0.002);
  double z = kNoObstacle;
  for (const Vector3& q : pts) z = std::min(z, q.z());
  EXPECT_NEAR(b.ground_clearance(Vector3(0, 0, 1.0), R), z, 2e-3);
  EXPECT_LE(b.ground_clearance(Vector3(0, 0, 1.0), R), z + 1e-12);
}

TEST(CollisionBody, FireflyAgreesWithItsSampledSurface) {
  const CollisionBody b = firefly();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> angle(-0.6, 0.6), yaw(-3.1, 3.1), off(-0.6, 0.6), edge(0.05, 1.0);
  int near_cases = 0, contacts = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const Vector3 p(0.3, -0.2, 1.5);
    const Matrix3 R = attitude(angle(rng), angle(rng), yaw(rng));
    const Vector3 size(edge(rng), edge(rng), edge(rng));
    const Vector3 center = p + Vector3(off(rng), off(rng), off(rng)) + 0.5 * size.cwiseProduct(Vector3(off(rng), off(rng), off(rng)));
    const double exact = b.box_clearance(p, R, center, size);
    const double sampled = sampled_clearance(surface_samples(b, p, R, 0.004), center, size);
    // The exact figure is a lower bound of the samples', within the sampling's resolution; a
    // contact leaves every iterate near 0 while a sample may lie inside.
    EXPECT_LE(exact, sampled + 1e-7) << trial;
    EXPECT_NEAR(exact, sampled, 4e-3) << trial;
    near_cases += sampled < 0.1;
    contacts += exact < 1e-6;
  }
  EXPECT_GE(near_cases, 10);  // the trials reach the cases that matter
  EXPECT_GE(contacts, 3);
}

TEST(CollisionBody, NearestOfSeveralBoxesIsTheMinimumOfEach) {
  const CollisionBody b = firefly();
  const std::vector<BoxObstacle> boxes = {{"pole", Vector3(1.0, 0.45, 2.0), Vector3(0.15, 0.15, 4.0)},
                                          {"bar", Vector3(1.5, 0.0, 2.6), Vector3(0.15, 3.0, 0.15)},
                                          {"box", Vector3(3.0, 0.3, 1.6), Vector3(0.2, 0.2, 0.2)}};
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> x(0.5, 3.5), y(-0.6, 0.6), z(1.2, 3.0), a(-0.5, 0.5);
  for (int trial = 0; trial < 200; ++trial) {
    const Vector3 p(x(rng), y(rng), z(rng));
    const Matrix3 R = attitude(a(rng), a(rng), 3.0 * a(rng));
    double each = kNoObstacle;
    for (const BoxObstacle& o : boxes) each = std::min(each, b.box_clearance(p, R, o.center, o.size));
    EXPECT_EQ(nearest_box_clearance(b, boxes, p, R), each) << trial;
  }
  EXPECT_EQ(nearest_box_clearance(b, {}, Vector3::Zero(), Matrix3::Identity()), kNoObstacle);
}

TEST(CollisionBody, BadGeometryIsNamed) {
  CollisionBody b;
  b.firefly.rotor_radius = -0.1;
  try {
    b.validate("vehicle.body");
    ADD_FAILURE() << "a negative rotor radius was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("vehicle.body.firefly.rotor_radius"), std::string::npos) << e.what();
  }
  b = CollisionBody{};
  b.firefly.rotors = 40;
  EXPECT_THROW(b.validate(), InvalidArgument);
}

}  // namespace
}  // namespace sightline
