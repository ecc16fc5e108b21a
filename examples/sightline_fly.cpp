// sightline_fly: one closed-loop flight of a scenario (the paper's scene by default).
// Writes into the output folder: log.csv (one line per 10 ms step), scene.csv (boxes,
// target, goals, spawns), scenario.yaml (the scenario as flown), summary.txt, and the
// plots of examples/plot_flight.py. Exit code 0 when the flight did not fail.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <sightline/sim/flight.hpp>

#include "cli_checks.hpp"
#include "write_file.hpp"

namespace {

using sightline_tools::write_file;

std::string scene_csv(const sightline::Scenario& s, const sightline::FlightLog& log) {
  std::string o = "kind,name,x,y,z,sx,sy,sz,vx,vy,vz,t\n";
  for (const auto& b : s.obstacles)
    o += fmt::format("box,{},{},{},{},{},{},{},0,0,0,0\n", b.name, b.center.x(), b.center.y(), b.center.z(),
                     b.size.x(), b.size.y(), b.size.z());
  const auto& t = s.target.position;
  o += fmt::format("target,target,{},{},{},{},{},{},0,0,0,0\n", t.x(), t.y(), t.z(), s.target.size, s.target.size,
                   s.target.size);
  for (std::size_t i = 0; i < log.goals.size(); ++i) {
    const auto& g = log.goals[i];
    o += fmt::format("goal,goal{},{},{},{},0,0,0,0,0,{},{}\n", i, g.goal.position.x(), g.goal.position.y(),
                     g.goal.position.z(), g.goal.yaw, g.t_given);
  }
  for (const auto& sp : log.spawns)
    o += fmt::format("spawn,dynamic,{},{},{},{},{},{},{},{},{},{}\n", sp.position.x(), sp.position.y(),
                     sp.position.z(), sp.size, sp.size, sp.size, sp.velocity.x(), sp.velocity.y(), sp.velocity.z(),
                     sp.t);
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Fly one closed-loop flight of a Sightline scenario and write its log, summary and plots.\n"
               "With no options: the paper's reference scene (examples/scenarios/paper.yaml), seed 1."};
  std::string scenario_file, out_dir = "sightline_flight", python = "/usr/bin/python3",
                             plot_script = SIGHTLINE_PLOT_SCRIPT;
  std::uint64_t seed = 0;
  bool no_plots = false;
  int goals = 0;
  double dynamic_delay = -1.0, dynamic_speed = -1.0, compute_delay = -1.0;
  bool delay_compensation = false;
  app.add_option("-s,--scenario", scenario_file, "YAML scenario file (default: the built-in paper scene)")
      ->check(CLI::ExistingFile);
  app.add_option("-o,--out", out_dir, "output folder (created if missing)")->capture_default_str();
  app.add_option("--seed", seed, "flight seed (default: the scenario's seed)")
      ->check(sightline_tools::integer_at_least(0));
  app.add_option("--goals", goals, "number of random goals (overrides goals.count)")
      ->check(sightline_tools::integer_at_least(1));
  app.add_option("--dynamic-delay", dynamic_delay, "enable the dynamic obstacle with this delay [s]")
      ->check(sightline_tools::finite_number(0.0));
  app.add_option("--dynamic-speed", dynamic_speed, "speed of the dynamic obstacle [m/s]")
      ->check(sightline_tools::finite_number(0.0));
  app.add_option("--compute-delay", compute_delay,
                 "simulated compute delay between measurement and command [s] (overrides controller.compute_delay)")
      ->check(sightline_tools::finite_number(0.0));
  app.add_flag("--delay-compensation", delay_compensation,
               "predict the state over the compute delay before solving (controller.delay_compensation)");
  app.add_flag("--no-plots", no_plots, "write the CSV and summary only");
  app.add_option("--python", python, "Python interpreter with matplotlib")->capture_default_str();
  app.add_option("--plot-script", plot_script, "the plotting script")->capture_default_str();
  if (const auto code = sightline_tools::parse(app, argc, argv)) return *code;

  try {
    sightline::Scenario s = scenario_file.empty() ? sightline::default_scenario() : sightline::load_scenario(scenario_file);
    if (goals > 0) s.goals.count = goals;
    if (dynamic_delay >= 0.0) {
      s.dynamic_obstacle.enabled = true;
      s.dynamic_obstacle.delay = dynamic_delay;
    }
    if (dynamic_speed >= 0.0) s.dynamic_obstacle.speed = dynamic_speed;
    if (compute_delay >= 0.0) s.controller.compute_delay = compute_delay;
    if (delay_compensation) s.controller.delay_compensation = true;
    s.validate();
    if (app.count("--seed") == 0) seed = s.seed;

    const sightline::FlightLog log = sightline::fly(s, seed);
    const std::filesystem::path dir(out_dir);
    std::filesystem::create_directories(dir);
    write_file(dir / "log.csv", sightline::flight_csv(log));
    write_file(dir / "scene.csv", scene_csv(s, log));
    write_file(dir / "scenario.yaml", sightline::to_yaml(s));
    const std::string summary = sightline::flight_summary(log);
    write_file(dir / "summary.txt", summary + "\n");
    fmt::print("{}\n", summary);
    if (!no_plots) {
      const std::string cmd = fmt::format("\"{}\" \"{}\" \"{}\"", python, plot_script, dir.string());
      if (std::system(cmd.c_str()) != 0) {
        fmt::print(stderr, "plotting failed: {}\n", cmd);
        return 2;
      }
    }
    fmt::print("wrote {}/{{log.csv, scene.csv, scenario.yaml, summary.txt{}}}\n", dir.string(),
               no_plots ? "" : ", trajectory.png, pixel_error.png, compute_time.png");
    return log.metrics.failed() ? 1 : 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "sightline_fly: {}\n", e.what());
    return 3;
  }
}
