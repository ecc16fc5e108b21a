#pragma once
// The campaign's tables, shared by sightline_campaign and the Python module (python/): the
// paper's Table I and II rows, and table.md from the rows' summaries. One definition, so that
// a campaign flown from Python writes the same table.md as the tool.
#include <algorithm>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include <sightline/sim/campaign.hpp>

namespace sightline_tools {

using sightline::CampaignRow;
using sightline::DirectionRule;
using sightline::FailureReason;
using sightline::FlightMetrics;
using sightline::FlightResult;
using sightline::RowSummary;
using sightline::Scenario;

/// One row of a paper table: the dynamic obstacle's setting and the paper's numbers.
struct PaperRow {
  std::optional<double> delay;  ///< [s]; none = static obstacles only
  std::optional<double> speed;  ///< [m/s]; none = the spawner's default rule
  double failure_pct, avg_px, max_px, torque, thrust_g;
};

// Tables I and II of the paper (sigma = 2 cm in every row).
inline const std::vector<PaperRow> kTable1 = {{std::nullopt, std::nullopt, 0.2, 53, 98, 0.029, 1.35},
                                       {0.2, std::nullopt, 0.4, 79, 129, 0.030, 1.39},
                                       {0.4, std::nullopt, 2.0, 84, 142, 0.031, 1.41},
                                       {0.6, std::nullopt, 10.4, 90, 151, 0.040, 1.47},
                                       {0.8, std::nullopt, 18.9, 92, 155, 0.040, 1.50},
                                       {1.0, std::nullopt, 24.8, 98, 157, 0.041, 1.52}};
inline const std::vector<PaperRow> kTable2 = {{0.2, 0.2, 1.9, 81, 101, 0.031, 1.40}, {0.2, 0.4, 3.5, 89, 111, 0.031, 1.41},
                                       {0.2, 0.6, 4.8, 90, 113, 0.034, 1.44}, {0.4, 0.2, 3.9, 93, 140, 0.032, 1.45},
                                       {0.4, 0.4, 7.4, 94, 147, 0.034, 1.44}, {0.4, 0.6, 11.9, 107, 151, 0.035, 1.49}};

inline std::string row_label(const PaperRow& r) {
  if (!r.delay) return "static";
  // No commas: labels are a CSV field.
  if (!r.speed) return fmt::format("dynamic delay {:.1f} s", *r.delay);
  return fmt::format("dynamic delay {:.1f} s speed {:.1f} m/s", *r.delay, *r.speed);
}

/// Table I: the spawner's direction rule of the scenario (per_axis, +-0.4 m/s by default);
/// Table II: a uniformly random direction at exactly the row's speed.
inline std::vector<CampaignRow> table_rows(const Scenario& base, int table) {
  std::vector<CampaignRow> rows;
  for (const PaperRow& p : table == 1 ? kTable1 : kTable2) {
    Scenario s = base;
    s.dynamic_obstacle.enabled = p.delay.has_value();
    if (p.delay) s.dynamic_obstacle.delay = *p.delay;
    if (p.speed) {
      s.dynamic_obstacle.speed = *p.speed;
      s.dynamic_obstacle.direction = DirectionRule::sphere;
    }
    rows.push_back({row_label(p), s});
  }
  return rows;
}

/// The paper's scene: default_scenario()'s boxes (geometry, not names) and target, whatever
/// the scenario is called.
inline bool is_paper_scene(const Scenario& s) {
  const Scenario paper = sightline::default_scenario();
  if (s.obstacles.size() != paper.obstacles.size() || s.target.position != paper.target.position) return false;
  for (std::size_t i = 0; i < s.obstacles.size(); ++i)
    if (s.obstacles[i].center != paper.obstacles[i].center || s.obstacles[i].size != paper.obstacles[i].size)
      return false;
  return true;
}

/// A random scene's sampler settings, for the scene line.
inline std::string scene_sampler_text(const sightline::SceneSettings& c) {
  const auto range = [](const sightline::Vector2& r) { return fmt::format("{:g}-{:g}", r[0], r[1]); };
  return fmt::format("{} poles {} x {} m, {} bars {} x {} m, {} boxes {} m; {:g} m from the target, {:g} m apart, "
                     "{:g} of the goal area free",
                     c.poles, range(c.pole_width), range(c.pole_height), c.bars, range(c.bar_thickness),
                     range(c.bar_length), c.boxes, range(c.box_size), c.target_margin, c.min_gap,
                     c.min_free_fraction);
}

inline std::string scene_line(const Scenario& s) {
  const sightline::Vector3& t = s.target.position;
  if (s.scene.sampler == sightline::SceneSampler::random)
    return fmt::format("Scene: {} (random scenes ({}), drawn from each flight's seed, target at ({:g}, {:g}, {:g}))",
                       s.name, scene_sampler_text(s.scene), t.x(), t.y(), t.z());
  return fmt::format("Scene: {} ({}: {} box(es), target at ({:g}, {:g}, {:g}))", s.name,
                     is_paper_scene(s) ? "the paper scene" : "a scene of its own", s.obstacles.size(), t.x(), t.y(),
                     t.z());
}

/// The moving cube's spawner as the rows fly it; delay and speed are the table's columns.
inline std::string spawner_line(const std::vector<CampaignRow>& rows) {
  const CampaignRow* first = nullptr;
  std::vector<std::string> rules;
  for (const CampaignRow& r : rows)
    if (r.scenario.dynamic_obstacle.enabled) {
      if (!first) first = &r;
      const std::string rule(sightline::to_string(r.scenario.dynamic_obstacle.direction));
      if (std::find(rules.begin(), rules.end(), rule) == rules.end()) rules.push_back(rule);
    }
  if (!first) return "Moving cube: none";
  const sightline::DynamicObstacleSettings& d = first->scenario.dynamic_obstacle;
  std::string joined;
  for (const std::string& r : rules) joined += (joined.empty() ? "" : " / ") + r;
  return fmt::format("Moving cube: {:g} m, spawned on the planned path {:g} s ahead plus {:g} of the goal jump "
                     "(the plan {}), jitter +-{:g} m, at least {:g} m from the vehicle{}; direction rule {}; delay and "
                     "speed per row",
                     d.size, d.lead_time, d.jump_fraction,
                     d.placement == sightline::SpawnPlacement::at_goal ? "when the goal is given" : "when it appears",
                     d.jitter, d.min_appear_distance,
                     d.min_goal_jump > 0.0 ? fmt::format(", only for goal jumps of {:g} m or more", d.min_goal_jump)
                                           : std::string(),
                     joined);
}

/// The deterministic part: failure rate, pixel errors, torque, thrust, next to the paper's.
inline std::string markdown_table(const std::vector<CampaignRow>& rows, const std::vector<RowSummary>& sums, int table,
                           const Scenario& base) {
  std::string o;
  const std::vector<PaperRow>* paper = table == 1 ? &kTable1 : table == 2 ? &kTable2 : nullptr;
  o += fmt::format("{}\n\n", paper ? fmt::format("Table {} (ours / paper)", table == 1 ? "I" : "II")
                                   : std::string("Campaign"));
  o += fmt::format("{}\n{}\n\n", scene_line(base), spawner_line(rows));
  o += "| row | delay [s] | speed [m/s] | flights | failure rate [%] | avg pixel error [px] | max pixel error [px] "
       "| torque [N m] | T_cmd [g] | sigma [cm] |\n";
  o += "|---|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const RowSummary& s = sums[i];
    const Scenario& sc = rows[i].scenario;
    const bool dyn = sc.dynamic_obstacle.enabled;
    const std::string delay = dyn ? fmt::format("{:.1f}", sc.dynamic_obstacle.delay) : "-";
    const std::string speed =
        dyn ? fmt::format("{:.1f}{}", sc.dynamic_obstacle.speed,
                          sc.dynamic_obstacle.direction == DirectionRule::per_axis ? " (per axis)" : "")
            : "-";
    auto pair = [&](double ours, double theirs, int digits) {
      return paper ? fmt::format("{:.{}f} / {:.{}f}", ours, digits, theirs, digits) : fmt::format("{:.{}f}", ours, digits);
    };
    const PaperRow* p = paper ? &(*paper)[i] : nullptr;
    o += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0f} |\n", rows[i].label, delay, speed, s.flights,
                     pair(s.failure_rate_pct, p ? p->failure_pct : 0.0, 1), pair(s.avg_pixel_error, p ? p->avg_px : 0.0, 0),
                     pair(s.max_pixel_error, p ? p->max_px : 0.0, 0), pair(s.avg_torque, p ? p->torque : 0.0, 3),
                     pair(s.avg_thrust_g, p ? p->thrust_g : 0.0, 2), 100.0 * base.noise.obstacle);
  }
  o += "\nFailures by cause, fallbacks and failed QPs (all steps of all flights)\n\n";
  o += "| row | obstacle | moving cube | ground | goal timeout | non-finite | min clearance [m] | fallback steps | "
       "failed-QP steps |\n|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const RowSummary& s = sums[i];
    o += fmt::format("| {} | {} | {} | {} | {} | {} | {:.3f} | {} | {} |\n", rows[i].label,
                     s.by_reason[static_cast<int>(FailureReason::obstacle_collision)],
                     s.by_reason[static_cast<int>(FailureReason::dynamic_collision)],
                     s.by_reason[static_cast<int>(FailureReason::ground_collision)],
                     s.by_reason[static_cast<int>(FailureReason::goal_timeout)],
                     s.by_reason[static_cast<int>(FailureReason::non_finite_command)], s.min_clearance, s.fallbacks,
                     s.failed_qps);
  }
  return o;
}

inline std::vector<RowSummary> row_summaries(std::size_t n_rows, const std::vector<FlightResult>& results) {
  std::vector<std::vector<FlightMetrics>> by_row(n_rows);
  for (const FlightResult& r : results) {
    if (r.row < 0 || static_cast<std::size_t>(r.row) >= n_rows)
      throw std::runtime_error(fmt::format("flight of row {} outside the table's {} rows", r.row, n_rows));
    by_row[static_cast<std::size_t>(r.row)].push_back(r.metrics);
  }
  std::vector<RowSummary> sums;
  for (const auto& m : by_row) sums.push_back(sightline::summarize(m));
  return sums;
}

/// Labels are a CSV field of flights.csv: commas become spaces.
inline void csv_safe_labels(std::vector<CampaignRow>& rows) {
  for (CampaignRow& r : rows) std::replace(r.label.begin(), r.label.end(), ',', ' ');
}

}  // namespace sightline_tools
