// Campaigns: the same results whatever the thread count and however the flights are sharded.
#include <algorithm>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sightline/sim/campaign.hpp"

namespace {

using namespace sightline;

std::vector<CampaignRow> small_rows() {
  Scenario s = default_scenario();
  s.goals.start_at_random_goal = true;
#if defined(SIGHTLINE_SANITIZED)
  s.goals.period = 0.6;  // sanitizer builds run ~10x slower: shorter flights, the same checks
#else
  s.goals.period = 2.5;  // short flights: a goal timeout is a valid outcome here
#endif
  CampaignRow a{"static", s};
  s.dynamic_obstacle.enabled = true;
  s.dynamic_obstacle.delay = 0.4;
  CampaignRow b{"dynamic 0.4 s", s};
  return {a, b};
}

TEST(Campaign, IdenticalWhateverTheThreadCount) {
  const auto rows = small_rows();
  CampaignOptions o;
  o.flights = 10;  // 2 rows x 10 = 20 flights
  o.threads = 1;
  const std::vector<FlightResult> one = run_campaign(rows, o);
  o.threads = 2;
  int calls = 0;
  o.progress = [&calls](int done, int total) {
    EXPECT_LE(done, total);
    ++calls;
  };
  const std::vector<FlightResult> two = run_campaign(rows, o);
  EXPECT_GE(calls, 1);
  ASSERT_EQ(one.size(), 20u);
  const std::string csv = campaign_csv(rows, one);
  EXPECT_EQ(csv, campaign_csv(rows, two));
  EXPECT_EQ(static_cast<std::size_t>(std::count(csv.begin(), csv.end(), '\n')), 21u);
  // Rows fly the same goals: same seeds per flight index.
  for (int i = 0; i < 10; ++i) EXPECT_EQ(one[static_cast<std::size_t>(i)].seed, one[static_cast<std::size_t>(10 + i)].seed);
  // The summary is a function of the metrics in flight order.
  std::vector<FlightMetrics> m1, m2;
  for (const auto& r : one) m1.push_back(r.metrics);
  for (const auto& r : two) m2.push_back(r.metrics);
  EXPECT_EQ(summarize(m1).avg_pixel_error, summarize(m2).avg_pixel_error);
  EXPECT_GT(pooled_timing(one, 0, FlightPhase::planning).steps, 0);
}

TEST(Campaign, ProgressReportsTheCurrentRowAndTheFailuresSoFar) {
  const auto rows = small_rows();
  CampaignOptions o;
  o.flights = 10;
  o.threads = 2;
  std::vector<CampaignProgress> reports;
  o.progress_report = [&reports](const CampaignProgress& p) { reports.push_back(p); };
  const std::vector<FlightResult> results = run_campaign(rows, o);
  ASSERT_FALSE(reports.empty());
  const int failed = static_cast<int>(
      std::count_if(results.begin(), results.end(), [](const FlightResult& r) { return r.metrics.failed(); }));
  EXPECT_GT(failed, 0) << "the short flights time out, so that the count below checks a count";
  for (std::size_t i = 1; i < reports.size(); ++i) {  // rows are flown in order; failures only add up
    EXPECT_GE(reports[i].row, reports[i - 1].row);
    EXPECT_GE(reports[i].failures, reports[i - 1].failures);
    EXPECT_LE(reports[i].failures, reports[i].done);
  }
  const CampaignProgress& last = reports.back();
  EXPECT_EQ(last.done, 20);
  EXPECT_EQ(last.total, 20);
  EXPECT_EQ(last.row, 1);
  EXPECT_EQ(last.failures, failed);
}

TEST(Campaign, ShardsPartitionTheFlights) {
  const auto rows = small_rows();
  CampaignOptions o;
  o.flights = 5;
  o.threads = 2;
  const std::string full = campaign_csv(rows, run_campaign(rows, o), false);
  o.shard_count = 2;
  o.shard_index = 1;
  const auto s1 = run_campaign(rows, o);
  o.shard_index = 2;
  const auto s2 = run_campaign(rows, o);
  EXPECT_EQ(s1.size() + s2.size(), 10u);
  // Merging the shards' lines and sorting by (row, flight) gives the full campaign.
  std::vector<FlightResult> merged = s1;
  merged.insert(merged.end(), s2.begin(), s2.end());
  std::sort(merged.begin(), merged.end(),
            [](const FlightResult& a, const FlightResult& b) { return a.row != b.row ? a.row < b.row : a.flight < b.flight; });
  EXPECT_EQ(campaign_csv(rows, merged, false), full);
  o.shard_index = 3;
  EXPECT_THROW((void)run_campaign(rows, o), InvalidArgument);
}

}  // namespace

// A regression guard on flight quality (issue 29): the paper scene's static row and Table I's
// weakest row (the cube 0.4 s after the goal, the reference's per-axis spawner), 100 fixed
// seeds each, as sightline_campaign --table 1 -n 100 flies them, with the default firefly body
// and the 0.4 s row once more with the sphere body (and the sphere's padding, body_aspect 1),
// which still fails often enough to show a change. The bounds are the counts measured on
// 2026-12-24 (Release, portable x86-64 build, obstacle_penalty 3e3/3e2, body_aspect 0.5): 0
// static failures and 2 at a 0.4 s delay (cube contacts) with the firefly; 8 at 0.4 s with the
// sphere (4 obstacle, 4 cube). A change that makes flights worse
// fails here; one that makes them better lowers the measured counts, to be restated here.
// The full tables at 1,000 flights a row are docs/experiments.md's, under the heavy label.
TEST(Campaign, FailuresOnFixedSeedsStayWithinTheMeasuredCounts) {
#if defined(SIGHTLINE_SANITIZED)
  GTEST_SKIP() << "a flight-quality figure of the Release build; sanitizer builds check memory, not outcomes";
#else
  Scenario s = default_scenario();
  ASSERT_EQ(s.vehicle.collision_body, BodyShape::firefly);
  CampaignRow still{"static", s};
  s.dynamic_obstacle.enabled = true;
  s.dynamic_obstacle.delay = 0.4;
  CampaignRow cube{"dynamic delay 0.4 s", s};
  s.vehicle.collision_body = BodyShape::sphere;
  s.controller.shaping.body_aspect = 1.0;  // a sphere's padding for the sphere
  CampaignRow sphere{"dynamic delay 0.4 s sphere", s};
  CampaignOptions o;
  o.flights = 100;
  o.threads = 2;
  const std::vector<FlightResult> results = run_campaign({still, cube, sphere}, o);
  ASSERT_EQ(results.size(), 300u);
  int failures[3] = {0, 0, 0};
  for (const FlightResult& r : results) failures[r.row] += r.metrics.failed();
  EXPECT_LE(failures[0], 0) << "static row";
  EXPECT_LE(failures[1], 2) << "dynamic delay 0.4 s row";
  EXPECT_LE(failures[2], 8) << "dynamic delay 0.4 s row, sphere body";
  // Not vacuous: the sphere's row does fail, so a broken metric (never failed) shows too, and
  // the firefly's verdicts are the less strict.
  EXPECT_GT(failures[2], 0);
  EXPECT_LE(failures[1], failures[2]);
#endif
}
