// sightline_fly: one closed-loop flight of a scenario (the paper's scene by default).
// Writes into the output folder: log.csv (one line per 10 ms step), scene.csv (boxes,
// target, goals, spawns), scenario.yaml (the scenario as flown: a random scene's boxes as drawn),
// summary.txt, the plots of examples/plot_flight.py, and replay.html (the flight in 3D in a
// browser: docs/replay.md).
// Exit code 0 when the flight did not fail.
// A flight of more than --stream-log-above steps streams log.csv to disk as it flies instead
// of holding it (and is not plotted or replayed), and reports its progress on stderr.
#include <algorithm>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <sightline/sim/flight.hpp>
#include <sightline/sim/replay.hpp>

#include "cli_checks.hpp"
#include "fly_options.hpp"
#include "write_file.hpp"

namespace {

using sightline_tools::write_file;

constexpr std::int64_t kProgressAbove = 100'000;

/// "sightline_fly: 40 % (400000 of 1000000 steps), goals reached: 12" on stderr at every 10 %.
class Progress final : public sightline::FlightObserver {
 public:
  Progress(std::int64_t total, double reach_tolerance)
      : total_(std::max<std::int64_t>(1, total)), reach_tolerance_(reach_tolerance) {}
  void on_step(const sightline::StepRecord& s) override {
    ++steps_;
    if (s.goal_distance <= reach_tolerance_ && s.goal != last_reached_) {
      last_reached_ = s.goal;
      ++reached_;
    }
    if (steps_ * 10 >= next_ * total_) {
      fmt::print(stderr, "sightline_fly: {} % ({} of {} steps), goals reached: {}\n", next_ * 10, steps_, total_,
                 reached_);
      ++next_;
    }
  }
 private:
  std::int64_t total_, steps_ = 0, next_ = 1;
  double reach_tolerance_;
  int reached_ = 0, last_reached_ = -1;
};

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
  sightline_tools::FlyOptions opt;
  opt.plot_script = SIGHTLINE_PLOT_SCRIPT;
  sightline_tools::add_fly_options(app, opt);
  if (const auto code = sightline_tools::parse(app, argc, argv)) return *code;

  try {
    const sightline::Scenario s = sightline_tools::apply_fly_options(
        opt.scenario_file.empty() ? sightline::default_scenario() : sightline::load_scenario(opt.scenario_file), opt,
        app.count("--seed") > 0);
    const std::uint64_t seed = opt.seed;
    const bool no_plots = opt.no_plots;
    const long long stream_above = opt.stream_above;
    const std::string& out_dir = opt.out_dir;
    // Legal but suspicious tunings: warned of on stderr and in summary.txt, not errors.
    std::vector<std::string> warnings = sightline::preflight_warnings(s, seed);
    for (const std::string& w : warnings) fmt::print(stderr, "warning: {}\n", w);

    const std::filesystem::path dir(out_dir);
    std::filesystem::create_directories(dir);
    sightline::Flight flight(s, seed);
    // The scene as flown: a random scene's boxes are drawn from the seed (scene.sampler).
    const sightline::Scenario& flown = flight.scenario();
    const bool stream = flight.planned_steps() > stream_above;
    std::optional<sightline::FlightCsvWriter> writer;
    if (stream) {
      writer.emplace((dir / "log.csv").string());
      flight.add_observer(*writer);
    }
    // The replay's horizon: the plan after every step (264 bytes a step), for held logs only.
    const bool replay = !opt.no_replay && !stream;
    const std::filesystem::path replay_path =
        opt.replay.empty() ? dir / "replay.html" : std::filesystem::path(opt.replay);
    std::ofstream replay_file;
    std::optional<sightline::PlanRecorder> plans;
    if (replay) {
      replay_file.open(replay_path, std::ios::binary);  // before the flight: a bad path fails at once
      if (!replay_file) throw std::runtime_error(fmt::format("--replay: cannot write {}", replay_path.string()));
      flight.add_observer(plans.emplace(flight.controller(), flown));
    }
    Progress progress(flight.planned_steps(), s.goals.reach_tolerance);
    if (opt.progress || flight.planned_steps() > kProgressAbove) flight.add_observer(progress);
    const sightline::FlightLog log = flight.run({.keep_steps = !stream});
    if (writer) writer->close();
    else write_file(dir / "log.csv", sightline::flight_csv(log));
    write_file(dir / "scene.csv", scene_csv(flown, log));
    write_file(dir / "scenario.yaml", sightline::to_yaml(flown));
    for (const std::string& w : sightline::tuning_warnings(s, log.metrics)) {
      fmt::print(stderr, "warning: {}\n", w);
      warnings.push_back(w);
    }
    const std::string summary = sightline::flight_summary(log);
    std::string summary_file = summary + "\n";
    for (const std::string& w : warnings) summary_file += "warning: " + w + "\n";
    write_file(dir / "summary.txt", summary_file);
    if (replay) {
      sightline::write_replay_html(replay_file, flown, log, plans->plans());
      replay_file.close();
      if (!replay_file) throw std::runtime_error(fmt::format("--replay: cannot write {}", replay_path.string()));
    }
    fmt::print("{}\n", summary);
    if (stream && !no_plots)
      fmt::print("not plotted: {} steps, more than --stream-log-above {} (log.csv was streamed)\n",
                 log.metrics.steps, stream_above);
    if (stream && !opt.no_replay)
      fmt::print("not replayed: {} steps, more than --stream-log-above {}\n", log.metrics.steps, stream_above);
    const bool plotted = !no_plots && !stream;
    if (plotted) {
      const std::string cmd = fmt::format("\"{}\" \"{}\" \"{}\"", opt.python, opt.plot_script, dir.string());
      if (std::system(cmd.c_str()) != 0) {
        fmt::print(stderr, "plotting failed: {}\n", cmd);
        return 2;
      }
    }
    fmt::print("wrote {}/{{log.csv, scene.csv, scenario.yaml, summary.txt{}}}\n", dir.string(),
               plotted ? ", trajectory.png, pixel_error.png, compute_time.png" : "");
    if (replay) fmt::print("wrote {} (open it in a browser)\n", replay_path.string());
    return log.metrics.failed() ? 1 : 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "sightline_fly: {}\n", e.what());
    return 3;
  }
}
