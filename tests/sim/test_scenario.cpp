// Scenario: the built-in paper scene, the shipped paper.yaml, bad files, round trip.
#include <cmath>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/sim/scenario.hpp"

namespace {

using sightline::BoxObstacle;
using sightline::default_scenario;
using sightline::parse_scenario;
using sightline::Rng;
using sightline::Scenario;
using sightline::ScenarioError;
using sightline::to_yaml;
using sightline::Vector2;
using sightline::Vector3;

// The message of the ScenarioError thrown by parsing `yaml`; fails the test if none is thrown.
std::string error_of(const std::string& yaml, std::string* key = nullptr) {
  try {
    (void)parse_scenario(yaml, "bad.yaml");
  } catch (const ScenarioError& e) {
    if (key) *key = e.key();
    EXPECT_EQ(e.file(), "bad.yaml");
    return e.what();
  }
  ADD_FAILURE() << "accepted:\n" << yaml;
  return {};
}

TEST(Scenario, DefaultIsThePaperScene) {
  const Scenario s = default_scenario();
  EXPECT_NO_THROW(s.validate());
  ASSERT_EQ(s.obstacles.size(), 4u);
  EXPECT_EQ(s.obstacles[0].center, Vector3(1.0, 0.45, 2.0));
  EXPECT_EQ(s.obstacles[1].center, Vector3(2.0, -0.45, 2.0));
  EXPECT_EQ(s.obstacles[2].size, Vector3(0.15, 3.0, 0.15));
  EXPECT_DOUBLE_EQ(s.obstacles[2].center.z(), 2.6);
  EXPECT_DOUBLE_EQ(s.obstacles[3].center.z(), 3.7);
  EXPECT_EQ(s.vehicle.start, Vector3(1.0, 0.0, 0.1));
  EXPECT_TRUE(s.goals.start_at_random_goal);  // hover-to-hover: each flight starts at a sampled goal
  EXPECT_EQ(s.target.position, Vector3(10.0, 0.0, 1.0));
  EXPECT_DOUBLE_EQ(s.noise.obstacle, 0.02);
  EXPECT_DOUBLE_EQ(s.vehicle.params.mass, 1.5435);
  EXPECT_EQ(s.controller.horizon, 10);
  EXPECT_EQ(s.controller.iterations_per_step, 1);
}

TEST(Scenario, ShippedPaperYamlEqualsTheDefault) {
  const Scenario s = sightline::load_scenario(SIGHTLINE_SCENARIO_DIR "/paper.yaml");
  EXPECT_EQ(to_yaml(s), to_yaml(default_scenario()));
}

TEST(Scenario, RoundTripIsExact) {
  Scenario s = default_scenario();
  s.name = "odd";
  s.seed = 18446744073709551615ULL;
  s.vehicle.params.mass = 1.0 / 3.0;
  s.goals.list = {Vector2(0.1, -2.0), Vector2(4.0, 2.5)};
  s.dynamic_obstacle.enabled = true;
  s.dynamic_obstacle.direction = sightline::DirectionRule::towards_vehicle;
  s.dynamic_obstacle.placement = sightline::SpawnPlacement::at_appearance;
  s.controller.obstacle_mode = sightline::ConstraintMode::hard;
  s.controller.obstacle_sweep = false;
  s.controller.speed_margin = 0.1 + 0.2;
  s.controller.avoidance_shape = sightline::AvoidanceShape::inverse_squared;
  s.controller.compute_delay = 0.004;
  s.controller.delay_compensation = true;
  s.controller.q_stage[4] = 0.1 + 0.2;
  s.controller.solver.tolerance = 1.0 / 7.0;
  s.controller.solver.hessian = sightline::HessianModel::gauss_newton;
  s.controller.solver.time_budget_us = 750.0;
  s.controller.solver.state_limit = 1e5;
  s.controller.solver.qp_factorization = sightline::QpFactorization::dense;
  s.controller.solver.qp_method = sightline::QpMethod::stagewise;
  s.controller.emergency.enabled = true;
  s.controller.emergency.guesses = 4;
  s.controller.emergency.max_iterations = 7;
  s.controller.emergency.on_margin = false;
  s.controller.emergency.offset = 1.0 / 3.0;
  s.controller.emergency.brake_time = 0.35;
  s.controller.emergency.feasibility_tolerance = 2.5e-5;
  s.controller.emergency.time_budget_us = 1500.0;
  s.obstacles.pop_back();
  const std::string y = to_yaml(s);
  const Scenario t = parse_scenario(y);
  EXPECT_EQ(to_yaml(t), y);
  EXPECT_EQ(t.vehicle.params.mass, s.vehicle.params.mass);
  EXPECT_EQ(t.controller.q_stage[4], s.controller.q_stage[4]);
  EXPECT_EQ(t.seed, s.seed);
  EXPECT_FALSE(t.controller.obstacle_sweep);
  EXPECT_EQ(t.controller.speed_margin, 0.1 + 0.2);
  EXPECT_EQ(t.controller.avoidance_shape, sightline::AvoidanceShape::inverse_squared);
  EXPECT_EQ(t.controller.compute_delay, 0.004);
  EXPECT_TRUE(t.controller.delay_compensation);
  EXPECT_EQ(t.controller.solver.tolerance, 1.0 / 7.0);
  EXPECT_EQ(t.controller.solver.hessian, sightline::HessianModel::gauss_newton);
  EXPECT_EQ(t.controller.solver.time_budget_us, 750.0);
  EXPECT_EQ(t.controller.solver.state_limit, 1e5);
  EXPECT_EQ(t.controller.solver.qp_factorization, sightline::QpFactorization::dense);
  EXPECT_EQ(t.controller.solver.qp_method, sightline::QpMethod::stagewise);
  EXPECT_EQ(t.dynamic_obstacle.placement, sightline::SpawnPlacement::at_appearance);
  EXPECT_TRUE(t.controller.emergency.enabled);
  EXPECT_EQ(t.controller.emergency.guesses, 4);
  EXPECT_EQ(t.controller.emergency.max_iterations, 7);
  EXPECT_FALSE(t.controller.emergency.on_margin);
  EXPECT_EQ(t.controller.emergency.offset, 1.0 / 3.0);
  EXPECT_EQ(t.controller.emergency.brake_time, 0.35);
  EXPECT_EQ(t.controller.emergency.feasibility_tolerance, 2.5e-5);
  EXPECT_EQ(t.controller.emergency.time_budget_us, 1500.0);
  EXPECT_EQ(t.obstacles.size(), 3u);
  EXPECT_EQ(t.goals.list.size(), 2u);

  s.obstacles.clear();
  EXPECT_TRUE(parse_scenario(to_yaml(s)).obstacles.empty());
}

TEST(Scenario, PartialFileKeepsDefaults) {
  const Scenario s = parse_scenario("dynamic_obstacle: {enabled: true, delay: 0.6}\nnoise: {obstacle: 0}\n");
  EXPECT_TRUE(s.dynamic_obstacle.enabled);
  EXPECT_DOUBLE_EQ(s.dynamic_obstacle.delay, 0.6);
  EXPECT_DOUBLE_EQ(s.noise.obstacle, 0.0);
  EXPECT_EQ(s.obstacles.size(), 4u);
}

TEST(Scenario, BadFilesNameTheKey) {
  std::string key;
  std::string m = error_of("vehicle:\n  mass: heavy\n", &key);
  EXPECT_EQ(key, "vehicle.mass");
  EXPECT_NE(m.find("bad.yaml:2"), std::string::npos) << m;
  EXPECT_NE(m.find("expected a number"), std::string::npos) << m;
  EXPECT_NE(m.find("'heavy'"), std::string::npos) << m;

  m = error_of("vehicle: {mas: 1.5}\n", &key);
  EXPECT_EQ(key, "vehicle.mas");
  EXPECT_NE(m.find("unknown key"), std::string::npos) << m;

  m = error_of("controller: {q_stage: [1, 2, 3]}\n", &key);
  EXPECT_EQ(key, "controller.q_stage");
  EXPECT_NE(m.find("sequence of 9 numbers"), std::string::npos) << m;

  m = error_of("vehicle: {body_radius: -0.3}\n", &key);  // type fine, range not
  EXPECT_EQ(key, "vehicle.body_radius");
  EXPECT_NE(m.find("must be > 0"), std::string::npos) << m;

  error_of("obstacles:\n  - {center: [1, 2, 3]}\n", &key);
  EXPECT_EQ(key, "obstacles[0].size");
  error_of("dynamic_obstacle: {direction: sideways}\n", &key);
  EXPECT_EQ(key, "dynamic_obstacle.direction");
  error_of("controller: {obstacle_sweep: 2}\n", &key);
  EXPECT_EQ(key, "controller.obstacle_sweep");
  m = error_of("controller: {speed_margin: -0.1}\n", &key);
  EXPECT_EQ(key, "controller.speed_margin");
  EXPECT_NE(m.find("-0.1"), std::string::npos) << m;
  m = error_of("controller: {avoidance_shape: cubic}\n", &key);
  EXPECT_EQ(key, "controller.avoidance_shape");
  EXPECT_NE(m.find("inverse_squared"), std::string::npos) << m;  // the choices are listed
  error_of("controller: {compute_delay: 0.5}\n", &key);  // beyond the 10 ms control period
  EXPECT_EQ(key, "controller.compute_delay");
  error_of("controller: {obstacle_mode: maybe}\n", &key);
  EXPECT_EQ(key, "controller.obstacle_mode");
  error_of("controller: {solver: {tolerance: -1e-6}}\n", &key);
  EXPECT_EQ(key, "controller.solver.tolerance");
  error_of("controller: {solver: {hessian: newton}}\n", &key);
  EXPECT_EQ(key, "controller.solver.hessian");
  error_of("controller: {solver: {qp_factorization: sparse}}\n", &key);
  EXPECT_EQ(key, "controller.solver.qp_factorization");
  error_of("controller: {solver: {qp_method: sparse}}\n", &key);
  EXPECT_EQ(key, "controller.solver.qp_method");
  error_of("controller: {solver: {time_budget_us: -5}}\n", &key);
  EXPECT_EQ(key, "controller.solver.time_budget_us");
  error_of("controller: {solver: {tol: 1e-3}}\n", &key);
  EXPECT_EQ(key, "controller.solver.tol");
  for (const auto& [yaml, field] : std::vector<std::pair<std::string, std::string>>{
           {"controller: {emergency: {guesses: 0}}\n", "controller.emergency.guesses"},
           {"controller: {emergency: {guesses: 7}}\n", "controller.emergency.guesses"},
           {"controller: {emergency: {guesses: 2.5}}\n", "controller.emergency.guesses"},
           {"controller: {emergency: {max_iterations: 0}}\n", "controller.emergency.max_iterations"},
           {"controller: {emergency: {offset: -0.5}}\n", "controller.emergency.offset"},
           {"controller: {emergency: {brake_time: 0}}\n", "controller.emergency.brake_time"},
           {"controller: {emergency: {feasibility_tolerance: .nan}}\n", "controller.emergency.feasibility_tolerance"},
           {"controller: {emergency: {time_budget_us: -1}}\n", "controller.emergency.time_budget_us"},
           {"controller: {emergency: {enabled: sometimes}}\n", "controller.emergency.enabled"},
           {"controller: {emergency: {starts: 3}}\n", "controller.emergency.starts"},
           {"controller: {iterations_per_step: 3, emergency: {enabled: true}}\n", "controller.emergency.enabled"},
       }) {
    const std::string msg = error_of(yaml, &key);
    EXPECT_EQ(key, field) << yaml << msg;
  }
  error_of("goals: {x_range: [5, -5]}\n", &key);
  EXPECT_EQ(key, "goals.x_range");
  error_of("controller: {horizon: 2.5}\n", &key);
  EXPECT_EQ(key, "controller.horizon");
  error_of("seed: -3\n", &key);
  EXPECT_EQ(key, "seed");
  error_of("goals: {start_at_random_goal: perhaps}\n", &key);
  EXPECT_EQ(key, "goals.start_at_random_goal");
  error_of("controller: {u_lb: [30, -0.45, -0.45, -1]}\n", &key);
  EXPECT_EQ(key, "controller.u_lb[0]");
  error_of("vehicle: {max_rotor_speed: 100}\n", &key);
  EXPECT_EQ(key, "vehicle.max_rotor_speed");
  error_of("- just\n- a list\n", &key);
  EXPECT_EQ(key, "(top level)");
  // Issue 27: each of these was accepted, or failed later without naming its key.
  m = error_of("target:\n  position: [10, 0, 1]\ntarget:\n  position: [5, 0, 1]\n", &key);
  EXPECT_EQ(key, "target");
  EXPECT_NE(m.find("repeated key (first at line 1)"), std::string::npos) << m;
  error_of("goals: {period: 1, period: 2}\n", &key);
  EXPECT_EQ(key, "goals.period");
  error_of("goals: {x_range: [-4, .inf]}\n", &key);  // only the minimum was checked
  EXPECT_EQ(key, "goals.x_range[1]");
  error_of("goals: {y_range: [-4, .nan]}\n", &key);
  EXPECT_EQ(key, "goals.y_range[1]");
  m = error_of("goals: {period: 3e7}\n", &key);  // wrapped to a timeout at the first step
  EXPECT_EQ(key, "goals.period");
  EXPECT_NE(m.find("at most 1e+07 control periods"), std::string::npos) << m;
  error_of("goals: {count: 1000000}\n", &key);  // bad_alloc, naming nothing
  EXPECT_EQ(key, "goals.count");
  m = error_of("durations: {plant_dt: 0.003}\n", &key);  // flown as 0.00333 before
  EXPECT_EQ(key, "durations.plant_dt");
  EXPECT_NE(m.find("must divide controller.control_period"), std::string::npos) << m;
  // Scenes that cannot be flown (issue 27): they passed and failed at 0.00 s.
  m = error_of("goals: {start_at_random_goal: false}\nvehicle: {start: [3, 0, 1]}\n"
               "obstacles:\n  - {center: [3, 0, 1], size: [1, 1, 2]}\n", &key);
  EXPECT_EQ(key, "vehicle.start");
  EXPECT_NE(m.find("clear of obstacles[0]"), std::string::npos) << m;
  error_of("goals: {start_at_random_goal: false}\nvehicle: {start: [3, 0, -1]}\nobstacles: []\n", &key);
  EXPECT_EQ(key, "vehicle.start");
  error_of("goals: {list: [[0, 0], [4, 0]]}\nobstacles:\n  - {center: [4, 0, 2], size: [1, 1, 6]}\n", &key);
  EXPECT_EQ(key, "goals.list[1]");
  m = error_of("camera: {pitch: -0.5}\n", &key);
  EXPECT_EQ(key, "camera.pitch");
  EXPECT_NE(m.find("under ground"), std::string::npos) << m;
  error_of("target: {position: [10, 0, -20]}\n", &key);
  EXPECT_EQ(key, "camera.pitch");
  error_of("target: {position: [10, 0, -20]}\ngoals: {list: [[0, 0]]}\n", &key);
  EXPECT_EQ(key, "goals.list[0]");
  m = error_of("vehicle: [unclosed\n", &key);
  EXPECT_NE(m.find("not valid YAML"), std::string::npos) << m;
}

// Issue 27: a stated flight volume and the target in view from every goal. Each of these was
// accepted before (pitch 1.5 sent the vehicle 71-94 m up; a goal on the target, or a range
// around it, left the target behind the camera).
TEST(Scenario, GoalsInsideTheVolumeAndFacingTheTarget) {
  std::string key;
  std::string m = error_of("camera: {pitch: 1.5}\n", &key);
  EXPECT_EQ(key, "camera.pitch");
  EXPECT_NE(m.find("outside the volume"), std::string::npos) << m;
  m = error_of("goals: {list: [[0, 0]]}\nvolume: {max: [50, 50, 3]}\n", &key);  // the goal is 3.13 m up
  EXPECT_EQ(key, "goals.list[0]");
  EXPECT_NE(m.find("outside the volume"), std::string::npos) << m;
  error_of("goals: {x_range: [-60, 5]}\n", &key);
  EXPECT_EQ(key, "goals.x_range");
  error_of("goals: {start_at_random_goal: false}\nvehicle: {start: [80, 0, 1]}\n", &key);
  EXPECT_EQ(key, "vehicle.start");
  m = error_of("volume: {min: [0, 0, 0], max: [10, -1, 5]}\n", &key);
  EXPECT_EQ(key, "volume.min[1]");
  EXPECT_NE(m.find("must be below volume.max[1] = -1"), std::string::npos) << m;
  error_of("volume: {max: [50, 50, .inf]}\n", &key);
  EXPECT_EQ(key, "volume.max[2]");
  m = error_of("goals: {list: [[10, 0]]}\n", &key);  // on the target itself
  EXPECT_EQ(key, "goals.list[0]");
  EXPECT_NE(m.find("behind the camera"), std::string::npos) << m;
  m = error_of("goals: {x_range: [5, 15]}\n", &key);  // the target inside the sampling range
  EXPECT_EQ(key, "goals.x_range");
  EXPECT_NE(m.find("nearest target.position"), std::string::npos) << m;
  // Close, but beside the optical axis by more than the image: the camera's offset from the
  // body centre (p_BC) at 0.2 m from the target.
  m = error_of("camera: {p_BC: [0.1, 0.15, -0.05]}\ngoals: {list: [[9.8, 0]]}\n", &key);
  EXPECT_EQ(key, "goals.list[0]");
  EXPECT_NE(m.find("outside the 752 x 480 px image"), std::string::npos) << m;

  // The paper's scene and a stated volume round-trip.
  const Scenario s = parse_scenario("volume: {min: [-6, -4, 0.5], max: [6, 4, 5]}\n");
  EXPECT_EQ(s.volume.min, Vector3(-6, -4, 0.5));
  EXPECT_EQ(s.volume.max, Vector3(6, 4, 5));
  EXPECT_EQ(to_yaml(parse_scenario(to_yaml(s))), to_yaml(s));
  EXPECT_NO_THROW(default_scenario().validate());
}

TEST(Scenario, MissingFileIsNamed) {
  try {
    (void)sightline::load_scenario("/nonexistent/dir/scene.yaml");
    FAIL();
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/scene.yaml"), std::string::npos);
  }
}

TEST(Scenario, SampledGoalsFaceTheTargetAndAvoidBoxes) {
  const Scenario s = default_scenario();
  Rng rng(7);
  for (int i = 0; i < 500; ++i) {
    const sightline::Goal g = sightline::sample_goal(s, rng);
    EXPECT_GE(g.position.x(), -5.0);
    EXPECT_LE(g.position.x(), 5.0);
    EXPECT_GE(g.position.y(), -3.0);
    EXPECT_LE(g.position.y(), 3.0);
    for (const BoxObstacle& b : s.obstacles) EXPECT_GE(sightline::box_distance(b, g.position), 0.5);
    const Vector3 off = s.target.position - g.position;
    EXPECT_NEAR(g.yaw, std::atan2(off.y(), off.x()), 1e-12);
    EXPECT_NEAR(-off.z() / off.head<2>().norm(), std::tan(0.21), 1e-12);  // the camera pitch looks at it
  }
}

TEST(Scenario, RngIsReproducible) {
  Rng a(42), b(42), c(43);
  for (int i = 0; i < 100; ++i) {
    const double x = a.normal();
    EXPECT_EQ(x, b.normal());
    EXPECT_NE(x, c.normal());
  }
  EXPECT_NE(Rng::derive(1, 0), Rng::derive(1, 1));
}

TEST(Scenario, BoxDistance) {
  const Vector3 c(0, 0, 0), size(2, 2, 2);
  EXPECT_DOUBLE_EQ(sightline::box_distance(c, size, Vector3(0.5, 0.5, 0.5)), 0.0);
  EXPECT_DOUBLE_EQ(sightline::box_distance(c, size, Vector3(3, 0, 0)), 2.0);
  EXPECT_DOUBLE_EQ(sightline::box_distance(c, size, Vector3(4, 5, 1)), 5.0);  // corner region: (3, 4, 0)
}

}  // namespace
