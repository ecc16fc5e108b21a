// The replay page's writer (sim/replay.hpp): the plan recorded at every step, the page filled
// in at its markers with the flight's JSON, and bad input named. What the page does in a
// browser is examples/replay_browser_test.py's (label "browser").
#include <cmath>
#include <sstream>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "sightline/core/error.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/replay.hpp"

namespace {

using namespace sightline;

Scenario cube_flight() {
  Scenario s = default_scenario();
  s.goals.period = 1.0;
  s.dynamic_obstacle.enabled = true;
  return s;
}

TEST(Replay, RecordsThePlanAtEveryStepAndFillsInThePage) {
  const Scenario s = cube_flight();
  Flight flight(s, 3);
  PlanRecorder plans(flight.controller(), s);
  flight.add_observer(plans);
  const FlightLog log = flight.run();
  ASSERT_EQ(log.steps.size(), 100u);
  ASSERT_EQ(plans.plans().nodes, s.controller.horizon + 1);
  ASSERT_EQ(plans.plans().positions.size(), log.steps.size() * static_cast<std::size_t>(s.controller.horizon + 1));
  // Node 0 of the plan is where the controller starts from: near the vehicle.
  const Vector3& first = plans.plans().positions.front();
  EXPECT_LT((first - log.steps.front().position).norm(), 0.1);
  ASSERT_FALSE(log.spawns.empty());

  std::ostringstream page;
  write_replay_html(page, s, log, plans.plans());
  const std::string html = page.str();
  EXPECT_EQ(html.find("/*@"), std::string::npos) << "a marker was left in the page";
  EXPECT_NE(html.find("Copyright 2010-2023 Three.js Authors"), std::string::npos);
  EXPECT_NE(html.find("window.sightlineReplay"), std::string::npos);
  EXPECT_NE(html.find(R"("steps":{"n":100)"), std::string::npos);
  EXPECT_NE(html.find(R"("plan":[[)"), std::string::npos);
  EXPECT_NE(html.find(fmt::format(R"("name":"{}")", s.obstacles.front().name)), std::string::npos);
  // inf (no cube yet) is null in JSON, never a bare inf.
  EXPECT_EQ(html.find(":inf"), std::string::npos);
  EXPECT_EQ(html.find(",inf"), std::string::npos);
  // Without plans the page has no horizon, and is still a page.
  std::ostringstream bare;
  write_replay_html(bare, s, log);
  EXPECT_EQ(bare.str().find(R"("plan":)"), std::string::npos);
}

TEST(Replay, NamesBadInput) {
  Scenario s = cube_flight();
  s.obstacles.front().name = "</script><b>";  // cannot close the page's script
  Flight flight(s, 3);
  const FlightLog log = flight.run({.max_steps = 5});
  std::ostringstream page;
  write_replay_html(page, s, log);
  EXPECT_EQ(page.str().find("</script><b>"), std::string::npos);
  EXPECT_NE(page.str().find(R"(\u003c/script>\u003cb>)"), std::string::npos);

  FlightPlans wrong{.nodes = 11, .node_dt = 0.2, .positions = {}};
  try {
    write_replay_html(page, s, log, wrong);
    FAIL() << "accepted plans of the wrong size";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("plans"), std::string::npos) << e.what();
  }
  FlightLog empty = log;
  empty.steps.clear();
  EXPECT_THROW(write_replay_html(page, s, empty), InvalidArgument);
  std::ostringstream failed;
  failed.setstate(std::ios::badbit);
  EXPECT_THROW(write_replay_html(failed, s, log), std::runtime_error);
}

}  // namespace
