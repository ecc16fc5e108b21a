// The random scene sampler (scene.sampler random, sim/scenario.hpp): deterministic per seed,
// different across seeds, its constraints on many seeds, bad settings named by key, the YAML
// round trip; a random-scene flight flies, logs and replays the scene it drew, and a small
// random-scene campaign runs.
#include <algorithm>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "sightline/sim/campaign.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/replay.hpp"
#include "sightline/sim/scenario.hpp"

namespace {

using namespace sightline;

Scenario random_scene() {
  Scenario s = default_scenario();
  s.scene.sampler = SceneSampler::random;
  s.obstacles.clear();
  return s;
}

bool same_boxes(const std::vector<BoxObstacle>& a, const std::vector<BoxObstacle>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].name != b[i].name || a[i].center != b[i].center || a[i].size != b[i].size) return false;
  return true;
}

// The ScenarioError key of parsing `yaml` ("" and a test failure if it is accepted); its
// message in *message.
std::string key_of(const std::string& yaml, std::string* message = nullptr) {
  try {
    (void)parse_scenario(yaml, "bad.yaml");
  } catch (const ScenarioError& e) {
    if (message) *message = e.what();
    return e.key();
  }
  ADD_FAILURE() << "accepted:\n" << yaml;
  return {};
}

TEST(SceneSampler, FixedIsTheScenarioItself) {
  const Scenario s = default_scenario();
  EXPECT_EQ(s.scene.sampler, SceneSampler::fixed);
  EXPECT_EQ(to_yaml(scenario_for_flight(s, 12345)), to_yaml(s));
}

TEST(SceneSampler, DeterministicPerSeedAndDifferentAcrossSeeds) {
  const Scenario s = random_scene();
  const Scenario a = scenario_for_flight(s, 7), b = scenario_for_flight(s, 7), c = scenario_for_flight(s, 8);
  ASSERT_EQ(a.obstacles.size(), 4u);
  EXPECT_TRUE(same_boxes(a.obstacles, b.obstacles));
  EXPECT_FALSE(same_boxes(a.obstacles, c.obstacles));
  // Flown as a fixed scene of the drawn boxes, everything else the scenario's.
  EXPECT_EQ(a.scene.sampler, SceneSampler::fixed);
  Scenario back = a;
  back.scene.sampler = SceneSampler::random;
  back.obstacles.clear();
  EXPECT_EQ(to_yaml(back), to_yaml(s));
  // The scene stream is its own: the same seed's boxes whatever the rest of the scenario's
  // streams draw, and different from one seed to the next in every box.
  int differing = 0;
  for (std::uint64_t seed = 0; seed < 50; ++seed)
    differing += !same_boxes(scenario_for_flight(s, seed).obstacles, scenario_for_flight(s, seed + 1).obstacles);
  EXPECT_EQ(differing, 50);
}

// Every constraint the sampler promises, on 500 seeds, with boxes and a gap as well.
TEST(SceneSampler, RespectsItsConstraintsOnManySeeds) {
  Scenario s = random_scene();
  s.scene.boxes = 2;
  s.scene.min_gap = 0.3;
  const SceneSettings& c = s.scene;
  const double z_top = detail::highest_goal(s);
  EXPECT_GT(z_top, 4.0);  // the farthest corner (-5, +-3) of the goal ranges
  const auto within = [](double v, const Vector2& r) { return v >= r[0] && v <= r[1]; };
  int along_x = 0, bars = 0;
  for (std::uint64_t seed = 0; seed < 500; ++seed) {
    const Scenario f = scenario_for_flight(s, seed);
    ASSERT_EQ(f.obstacles.size(), 6u);
    EXPECT_NO_THROW(f.validate()) << seed;
    for (std::size_t i = 0; i < f.obstacles.size(); ++i) {
      const BoxObstacle& b = f.obstacles[i];
      EXPECT_GE(b.center.x(), s.goals.x_min);
      EXPECT_LE(b.center.x(), s.goals.x_max);
      EXPECT_GE(b.center.y(), s.goals.y_min);
      EXPECT_LE(b.center.y(), s.goals.y_max);
      EXPECT_GE(box_distance(b, s.target.position), c.target_margin) << b.name;
      EXPECT_GE(b.center.z() - 0.5 * b.size.z(), -1e-12) << b.name << ": under ground";
      if (i < 2) {
        EXPECT_EQ(b.name, fmt::format("pole{}", i));
        EXPECT_NEAR(b.center.z(), 0.5 * b.size.z(), 1e-12) << "a pole stands on the ground";
        EXPECT_EQ(b.size.x(), b.size.y());
        EXPECT_TRUE(within(b.size.x(), c.pole_width) && within(b.size.z(), c.pole_height)) << b.size.transpose();
      } else if (i < 4) {
        EXPECT_EQ(b.name, fmt::format("bar{}", i - 2));
        ++bars;
        const bool x_long = b.size.x() > b.size.y();
        along_x += x_long;
        const double length = x_long ? b.size.x() : b.size.y(), thick = x_long ? b.size.y() : b.size.x();
        EXPECT_EQ(thick, b.size.z());
        EXPECT_TRUE(within(length, c.bar_length) && within(thick, c.bar_thickness)) << b.size.transpose();
        EXPECT_LE(b.center.z(), z_top);
      } else {
        EXPECT_EQ(b.name, fmt::format("box{}", i - 4));
        for (int k = 0; k < 3; ++k) EXPECT_TRUE(within(b.size[k], c.box_size)) << b.size.transpose();
        EXPECT_LE(b.center.z(), z_top);
      }
      for (std::size_t j = 0; j < i; ++j) {
        const BoxObstacle& o = f.obstacles[j];
        const Vector3 gaps = ((b.center - o.center).cwiseAbs() - 0.5 * (b.size + o.size)).cwiseMax(0.0);
        EXPECT_GE(gaps.norm(), c.min_gap) << b.name << " and " << o.name << " of seed " << seed;
      }
    }
    // The goal sampler finds its goals, clear by goals.obstacle_margin, as in the fixed scene.
    Rng goals(seed);
    for (int g = 0; g < 5; ++g) {
      const Goal goal = sample_goal(f, goals);
      for (const BoxObstacle& b : f.obstacles) EXPECT_GE(box_distance(b, goal.position), s.goals.obstacle_margin);
    }
  }
  // Both orientations of bars occur (about half each).
  EXPECT_GT(along_x, bars / 4);
  EXPECT_LT(along_x, 3 * bars / 4);
}

// A stated start and goal list are kept clear of every drawn box by the body radius.
TEST(SceneSampler, KeepsTheStartAndTheListedGoalsClear) {
  Scenario s = random_scene();
  s.goals.start_at_random_goal = false;
  s.goals.list = {Vector2(4.0, -2.0), Vector2(-3.0, 1.0)};
  s.scene.poles = 4;
  s.scene.boxes = 1;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    const Scenario f = scenario_for_flight(s, seed);
    for (const BoxObstacle& b : f.obstacles) {
      EXPECT_GE(box_distance(b, s.vehicle.start), s.vehicle.body_radius);
      for (const Vector2& xy : s.goals.list)
        EXPECT_GE(box_distance(b, goal_facing_target(xy, s.target.position, s.camera.pitch).position),
                  s.vehicle.body_radius);
    }
  }
}

TEST(SceneSampler, BadSettingsNameTheirField) {
  std::string m;
  EXPECT_EQ(key_of("scene: {sampler: sometimes}\n", &m), "scene.sampler");
  EXPECT_NE(m.find("fixed, random"), std::string::npos) << m;
  EXPECT_EQ(key_of("scene: {poles: -1}\n", &m), "scene.poles");
  EXPECT_NE(m.find("-1"), std::string::npos) << m;
  EXPECT_EQ(key_of("scene: {bars: 9}\n"), "scene.bars");
  EXPECT_EQ(key_of("scene: {boxes: two}\n"), "scene.boxes");
  EXPECT_EQ(key_of("scene: {pole_width: [0.3, 0.1]}\n", &m), "scene.pole_width");
  EXPECT_NE(m.find("[0.3, 0.1]"), std::string::npos) << m;
  EXPECT_EQ(key_of("scene: {pole_height: [0, 4]}\n"), "scene.pole_height");
  EXPECT_EQ(key_of("scene: {bar_thickness: [0.1]}\n"), "scene.bar_thickness");
  EXPECT_EQ(key_of("scene: {bar_length: [.nan, 3]}\n"), "scene.bar_length");
  EXPECT_EQ(key_of("scene: {box_size: [1, -1]}\n"), "scene.box_size");
  EXPECT_EQ(key_of("scene: {target_margin: 0}\n"), "scene.target_margin");
  EXPECT_EQ(key_of("scene: {min_gap: -0.1}\n"), "scene.min_gap");
  EXPECT_EQ(key_of("scene: {min_free_fraction: 1.5}\n"), "scene.min_free_fraction");
  EXPECT_EQ(key_of("scene: {colour: red}\n"), "scene.colour");
  // A random scene draws the boxes: a list beside it is an error, not silently dropped.
  EXPECT_EQ(key_of("scene: {sampler: random}\n", &m), "obstacles");
  EXPECT_NE(m.find("4 box(es)"), std::string::npos) << m;
  EXPECT_EQ(key_of("scene: {sampler: random, poles: 4, bars: 3, boxes: 1}\nobstacles: []\n"
                   "dynamic_obstacle: {enabled: true}\n",
                   &m),
            "scene");
  EXPECT_NE(m.find("at most 7 boxes"), std::string::npos) << m;
  // Settings that leave no scene at all: a clear error after a bounded number of draws.
  EXPECT_EQ(key_of("scene: {sampler: random, poles: 0, bars: 0, boxes: 7, box_size: [3, 4], min_free_fraction: "
                   "0.9}\nobstacles: []\n",
                   &m),
            "scene");
  EXPECT_NE(m.find("no scene in 1000 draws"), std::string::npos) << m;
  // The same settings with a fixed scene are not drawn, so they are fine.
  EXPECT_NO_THROW((void)parse_scenario("scene: {poles: 0, bars: 0, boxes: 7, box_size: [3, 4]}\n"));
}

TEST(SceneSampler, RoundTripIsExact) {
  Scenario s = random_scene();
  s.scene.poles = 3;
  s.scene.bars = 1;
  s.scene.boxes = 2;
  s.scene.pole_width = Vector2(0.12, 0.25);
  s.scene.pole_height = Vector2(2.5, 1.0 / 0.3);
  s.scene.bar_thickness = Vector2(0.05, 0.1);
  s.scene.bar_length = Vector2(1.0, 4.0);
  s.scene.box_size = Vector2(0.2, 0.2);
  s.scene.target_margin = 1.5;
  s.scene.min_gap = 0.1 + 0.2;
  s.scene.min_free_fraction = 0.4;
  const std::string y = to_yaml(s);
  const Scenario t = parse_scenario(y);
  EXPECT_EQ(to_yaml(t), y);
  EXPECT_EQ(t.scene.sampler, SceneSampler::random);
  EXPECT_EQ(t.scene.pole_height, s.scene.pole_height);
  EXPECT_EQ(t.scene.min_gap, s.scene.min_gap);
  EXPECT_EQ(t.scene.boxes, 2);
  EXPECT_TRUE(t.obstacles.empty());
  // The default scene's keys read back as the default.
  EXPECT_EQ(to_yaml(parse_scenario(to_yaml(default_scenario()))), to_yaml(default_scenario()));
}

// A random-scene flight flies the boxes drawn from its seed, logs them, writes them as its
// scenario, and that scenario flies the same flight again.
TEST(SceneSampler, RandomSceneFlightFliesLogsAndReplaysItsScene) {
  Scenario s = random_scene();
  s.goals.period = 1.5;
  const std::uint64_t seed = 21;
  Flight flight(s, seed);
  const Scenario& flown = flight.scenario();
  EXPECT_TRUE(same_boxes(flown.obstacles, scenario_for_flight(s, seed).obstacles));
  PlanRecorder plans(flight.controller(), flown);
  flight.add_observer(plans);
  const FlightLog log = flight.run();
  ASSERT_FALSE(log.steps.empty());
  EXPECT_TRUE(same_boxes(log.obstacles, flown.obstacles));
  // The distances the loop measured are to the drawn boxes.
  for (const StepRecord& r : log.steps) ASSERT_EQ(r.static_distance, nearest_box_distance(log.obstacles, r.position));

  // The written scenario (a fixed scene of the drawn boxes) and the random one fly it again.
  const Scenario written = parse_scenario(to_yaml(flown));
  for (const Scenario& again : {written, s}) {
    const FlightLog b = fly(again, seed);
    ASSERT_EQ(b.steps.size(), log.steps.size());
    for (std::size_t k = 0; k < log.steps.size(); ++k) {
      ASSERT_EQ(b.steps[k].position, log.steps[k].position) << k;
      ASSERT_EQ(b.steps[k].command, log.steps[k].command) << k;
    }
  }
  // The fixed scene's flights log the scenario's own boxes.
  Scenario fixed = default_scenario();
  fixed.goals.period = 0.1;
  EXPECT_TRUE(same_boxes(fly(fixed, seed).obstacles, fixed.obstacles));

  // The replay page shows the drawn boxes, given the flown or the random scenario.
  for (const Scenario* page_scenario : {&flown, static_cast<const Scenario*>(&s)}) {
    std::ostringstream page;
    write_replay_html(page, *page_scenario, log, plans.plans());
    for (const BoxObstacle& b : log.obstacles)
      EXPECT_NE(page.str().find(fmt::format(R"("name":"{}","c":[{:.3f})", b.name, b.center.x())), std::string::npos)
          << b.name;
  }
}

// Rows of a campaign fly the same scene for the same flight index: one scene per seed.
TEST(SceneSampler, SmallRandomSceneCampaignRuns) {
  Scenario s = random_scene();
  s.goals.period = 1.0;
  CampaignRow a{"static", s};
  s.dynamic_obstacle.enabled = true;
  CampaignRow b{"dynamic", s};
  CampaignOptions o;
  o.flights = 3;
  o.threads = 1;
  const std::vector<FlightResult> r = run_campaign({a, b}, o);
  ASSERT_EQ(r.size(), 6u);
  std::vector<std::vector<BoxObstacle>> scenes;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(r[static_cast<std::size_t>(i)].seed, r[static_cast<std::size_t>(3 + i)].seed);
    EXPECT_GT(r[static_cast<std::size_t>(i)].metrics.steps, 0);
    scenes.push_back(scenario_for_flight(a.scenario, r[static_cast<std::size_t>(i)].seed).obstacles);
  }
  EXPECT_FALSE(same_boxes(scenes[0], scenes[1]));
  EXPECT_FALSE(same_boxes(scenes[1], scenes[2]));
}

}  // namespace
