#pragma once
// The tools' fuzz target (issue 27): a scenario and sightline_fly's flags, through the very
// option declarations and validation the tool runs (examples/fly_options.hpp), then flown as
// the tool flies it, shortened. Shared by fuzz_tools.cpp (libFuzzer) and test_fuzz_regressions
// (the default suite), which replays tests/fuzz/corpus/tools. docs/fuzzing.md.
//
// Input: the first line is the command line (flags only, as after "sightline_fly"), the rest is
// the scenario's YAML (none: the built-in paper scene, as the tool without -s).
// Contract: the input is rejected by CLI11 (which names the option) or with a ScenarioError or
// InvalidArgument naming a key or field; or it flies, and every command of the flight is
// finite. Nothing else escapes. Options that name files (-s, -o, --python, --plot-script) are
// outside the target: such inputs are skipped.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <string>
#include <typeinfo>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "fly_options.hpp"
#include "sightline/core/error.hpp"
#include "sightline/sim/flight.hpp"
#include "sightline/sim/scenario.hpp"

namespace sightline_fuzz {

/// Control steps flown per input: kToolsFlightWork / (horizon x iterations_per_step), in
/// [1, kToolsMaxSteps], so that the costliest legal tuning stays within the fuzzer's timeout.
inline constexpr std::int64_t kToolsFlightWork = 20'000;
inline constexpr std::int64_t kToolsMaxSteps = 50;

inline std::string tools_one_input(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::size_t nl = text.find('\n');
  const std::string flags = nl == std::string::npos ? text : text.substr(0, nl);
  const std::string yaml = nl == std::string::npos ? std::string() : text.substr(nl + 1);

  CLI::App app{"sightline_fly"};
  sightline_tools::FlyOptions options;
  sightline_tools::add_fly_options(app, options);
  try {
    app.parse(flags, false);
  } catch (const CLI::ParseError&) {
    return "";  // CLI11's message names the option; the tool exits 3
  } catch (const std::exception& e) {
    return fmt::format("the command line let a {} escape: {}", typeid(e).name(), e.what());
  }
  for (const char* file_option : {"--scenario", "--out", "--python", "--plot-script"})
    if (app.count(file_option) > 0) return "";

  sightline::Scenario s;
  try {
    s = sightline_tools::apply_fly_options(
        yaml.empty() ? sightline::default_scenario() : sightline::parse_scenario(yaml, "<fuzz>"), options,
        app.count("--seed") > 0);
  } catch (const sightline::ScenarioError&) {
    return "";  // names the file and the key
  } catch (const sightline::InvalidArgument& e) {
    if (e.field().empty()) return fmt::format("rejected without naming a field: {}", e.what());
    return "";
  } catch (const std::exception& e) {
    return fmt::format("the scenario let a {} escape: {}", typeid(e).name(), e.what());
  }

  try {
    (void)sightline::preflight_warnings(s, options.seed);
    sightline::Flight flight(s, options.seed);
    const std::int64_t work = std::int64_t{s.controller.horizon} * s.controller.iterations_per_step;
    const std::int64_t steps = std::clamp<std::int64_t>(kToolsFlightWork / work, 1, kToolsMaxSteps);
    const sightline::FlightLog log = flight.run({.keep_steps = true, .max_steps = steps});
    for (const sightline::StepRecord& r : log.steps)
      if (!r.command.allFinite())
        return fmt::format("a non-finite command at t = {} s: ({}, {}, {}, {})", r.t, r.command[0], r.command[1],
                           r.command[2], r.command[3]);
    if (log.metrics.failure == sightline::FailureReason::non_finite_command)
      return "the flight ended in non_finite_command";
    (void)sightline::tuning_warnings(s, log.metrics);
    (void)sightline::flight_summary(log);
    (void)sightline::flight_csv(log);
  } catch (const std::exception& e) {
    return fmt::format("an accepted scenario's flight threw a {}: {}", typeid(e).name(), e.what());
  }
  return "";
}

}  // namespace sightline_fuzz
