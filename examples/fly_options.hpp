#pragma once
// sightline_fly's options: declared on a CLI::App, then applied to a scenario and validated.
// One path for the tool and for the tools' fuzz target (tests/fuzz/tools_harness.hpp), so that what
// the fuzzer checks is what the tool runs.
#include <cstdint>
#include <string>

#include <CLI/CLI.hpp>

#include <sightline/sim/scenario.hpp>

#include "cli_checks.hpp"

namespace sightline_tools {

struct FlyOptions {
  std::string scenario_file;  ///< empty: the built-in paper scene
  std::string out_dir = "sightline_flight";
  std::uint64_t seed = 0;  ///< used when --seed was given
  int goals = 0;           ///< 0: the scenario's goals.count
  double dynamic_delay = -1.0, dynamic_speed = -1.0, compute_delay = -1.0;  ///< < 0: the scenario's
  bool delay_compensation = false;
  bool no_plots = false;
  std::string replay;      ///< empty: <out>/replay.html
  bool no_replay = false;
  bool progress = false;  ///< report progress on stderr (always for flights of more than 1e5 steps)
  /// Held, a step costs its record (256 bytes) and its log line (about 280 bytes) until the
  /// log is written: 2e5 steps (2,000 s at 100 Hz) some 110 MB. Streamed, 8 bytes a step.
  long long stream_above = 200'000;
  std::string python = "/usr/bin/python3";
  std::string plot_script;
};

/// Declares every option of sightline_fly on `app`, each number through cli_checks.hpp.
inline void add_fly_options(CLI::App& app, FlyOptions& o) {
  app.add_option("-s,--scenario", o.scenario_file, "YAML scenario file (default: the built-in paper scene)")
      ->check(CLI::ExistingFile);
  app.add_option("-o,--out", o.out_dir, "output folder (created if missing)")->capture_default_str();
  app.add_option("--seed", o.seed, "flight seed (default: the scenario's seed)")->check(seed_number());
  app.add_option("--goals", o.goals, "number of random goals (overrides goals.count)")->check(integer_at_least(1));
  app.add_option("--dynamic-delay", o.dynamic_delay, "enable the dynamic obstacle with this delay [s]")
      ->check(finite_number(0.0));
  app.add_option("--dynamic-speed", o.dynamic_speed, "speed of the dynamic obstacle [m/s]")->check(finite_number(0.0));
  app.add_option("--compute-delay", o.compute_delay,
                 "simulated compute delay between measurement and command [s] (overrides controller.compute_delay)")
      ->check(finite_number(0.0));
  app.add_flag("--delay-compensation", o.delay_compensation,
               "predict the state over the compute delay before solving (controller.delay_compensation)");
  app.add_flag("--no-plots", o.no_plots, "write the CSV and summary only");
  app.add_option("--replay", o.replay, "where to write the flight's 3D replay page (default: replay.html in the "
                                       "output folder; docs/replay.md)");
  app.add_flag("--no-replay", o.no_replay, "write no replay page")->excludes("--replay");
  app.add_flag("--progress", o.progress, "report progress on stderr at every 10 % (default: flights of more than "
                                         "100000 control steps)");
  app.add_option("--stream-log-above", o.stream_above,
                 "stream log.csv to disk, unplotted, for flights of more than this many control steps")
      ->capture_default_str()
      ->check(integer_at_least(0));
  app.add_option("--python", o.python, "Python interpreter with matplotlib")->capture_default_str();
  app.add_option("--plot-script", o.plot_script, "the plotting script")->capture_default_str();
}

/// The scenario as flown: `s` with the options' overrides, validated (InvalidArgument naming
/// the field otherwise). `seed_given`: --seed was on the command line; else the scenario's.
inline sightline::Scenario apply_fly_options(sightline::Scenario s, FlyOptions& o, bool seed_given) {
  if (o.goals > 0) s.goals.count = o.goals;
  if (o.dynamic_delay >= 0.0) {
    s.dynamic_obstacle.enabled = true;
    s.dynamic_obstacle.delay = o.dynamic_delay;
  }
  if (o.dynamic_speed >= 0.0) s.dynamic_obstacle.speed = o.dynamic_speed;
  if (o.compute_delay >= 0.0) s.controller.compute_delay = o.compute_delay;
  if (o.delay_compensation) s.controller.delay_compensation = true;
  s.validate();
  if (!seed_given) o.seed = s.seed;
  return s;
}

}  // namespace sightline_tools
