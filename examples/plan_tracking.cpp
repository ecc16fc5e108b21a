// sightline_plan_tracking: how far the flown path is from the planned one. Flies the rows of
// Table I (or the scenario as one row) on the campaign's seeds, one flight at a time, and
// reports per row the error between the plan's position --lookahead ahead and where the vehicle
// is that much later (sim/plan_tracking.hpp): RMS over every step of every flight, the mean of
// the flights' RMS, the largest, and the failed flights. Compare two -s files on the same seeds.
#include <cstdint>
#include <exception>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <sightline/sim/flight.hpp>
#include <sightline/sim/plan_tracking.hpp>

#include "campaign_table.hpp"
#include "cli_checks.hpp"

int main(int argc, char** argv) {
  CLI::App app{"Plan-tracking error of closed-loop flights: the plan's position --lookahead ahead against the\n"
               "vehicle's true position that much later, per row, on the campaign's seeds\n"
               "(flight i: derive(seed, i))."};
  std::string scenario_file;
  int flights = 20, table = 0;
  double lookahead = 0.2;
  app.add_option("-s,--scenario", scenario_file, "YAML scenario (default: the built-in paper scene)")
      ->check(CLI::ExistingFile);
  app.add_option("-n,--flights", flights, "flights per row")
      ->capture_default_str()
      ->check(sightline_tools::integer_at_least(1));
  app.add_option("--table", table, "rows of the paper's Table 1 or 2 (default: the scenario as one row)")
      ->check(CLI::IsMember({1, 2}));
  app.add_option("--lookahead", lookahead, "[s] how far ahead in the plan (a multiple of the control period)")
      ->capture_default_str()
      ->check(sightline_tools::finite_number(0.0, 100.0, true));
  if (const auto code = sightline_tools::parse(app, argc, argv)) return *code;
  try {
    const sightline::Scenario base =
        scenario_file.empty() ? sightline::default_scenario() : sightline::load_scenario(scenario_file);
    const std::vector<sightline::CampaignRow> rows =
        table ? sightline_tools::table_rows(base, table) : std::vector<sightline::CampaignRow>{{base.name, base}};
    const auto& a = base.controller.attitude_model;
    fmt::print("Attitude model tau_roll {}, tau_pitch {}, k_roll {}, k_pitch {}; {} flights a row, lookahead {} s\n\n",
               a.tau_roll, a.tau_pitch, a.k_roll, a.k_pitch, flights, lookahead);
    fmt::print("| row | failed | tracking RMS [m] | mean of flight RMS [m] | mean [m] | max [m] |\n");
    fmt::print("|---|---|---|---|---|---|\n");
    for (const sightline::CampaignRow& row : rows) {
      sightline::PlanTrackingStats all;
      double flight_rms = 0.0;
      int failed = 0;
      for (int i = 0; i < flights; ++i) {
        const std::uint64_t seed = sightline::Rng::derive(row.scenario.seed, static_cast<std::uint64_t>(i));
        sightline::Flight flight(row.scenario, seed);
        sightline::PlanTracker tracker(flight.controller(), lookahead, row.scenario.controller.control_period);
        flight.add_observer(tracker);
        failed += flight.run({.keep_steps = false}).metrics.failed() ? 1 : 0;
        all.merge(tracker.stats());
        flight_rms += tracker.stats().rms();
      }
      fmt::print("| {} | {} | {:.4f} | {:.4f} | {:.4f} | {:.3f} |\n", row.label, failed, all.rms(),
                 flight_rms / flights, all.mean(), all.max);
    }
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "sightline_plan_tracking: {}\n", e.what());
    return 3;
  }
}
