// sightline_soak: the fault-injection soak (docs/reliability.md). Flies the default scenario in
// closed loop for --steps control steps, injecting NaN/Inf/absurd state estimates, obstacles on
// and around the vehicle, obstacle-count jumps, a target behind or at the camera, teleports, a
// tiny time budget and forced QP/Ipopt failures, and checks every step (sim/soak.hpp).
// Prints the report and writes soak.md and soak.csv into the output folder.
// Exit code 0 when there was no violation, 1 otherwise.
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <sightline/sim/scenario.hpp>
#include <sightline/sim/soak.hpp>

#include "cli_checks.hpp"
#include "write_file.hpp"

using sightline_tools::write_file;

int main(int argc, char** argv) {
  CLI::App app{"Fault-injection soak of the Sightline NMPC in closed-loop flight (docs/reliability.md).\n"
               "Writes soak.md and soak.csv; exits 1 on any violation."};
  sightline::SoakSettings s;
  std::string out_dir = "sightline_soak", scenario_file;
  bool no_ipopt = false;
  app.add_option("-n,--steps", s.steps, "control steps (10 ms each)")
      ->capture_default_str()
      ->check(sightline_tools::integer_at_least(1));
  app.add_option("--seed", s.seed, "seed of faults, goals, noise and teleports")
      ->capture_default_str()
      ->check(sightline_tools::seed_number());
  app.add_option("--fault-rate", s.fault_rate, "probability that a fault starts at a normal step")
      ->capture_default_str()
      ->check(sightline_tools::finite_number(0.0, 1.0));
  app.add_option("--max-fault-steps", s.max_fault_steps, "a fault lasts 1..this many steps")
      ->capture_default_str()
      ->check(sightline_tools::integer_at_least(1));
  app.add_option("--recovery-bound", s.recovery_bound, "steps after a fault clears within which the step must be normal")
      ->capture_default_str()
      ->check(sightline_tools::integer_at_least(0));
  app.add_option("--budget-us", s.budget_us, "wall-clock budget per control step [us]; 0 = none")
      ->capture_default_str()
      ->check(sightline_tools::finite_number(0.0));
  app.add_option("-s,--scenario", scenario_file, "YAML scenario (default: the built-in paper scene)")
      ->check(CLI::ExistingFile);
  app.add_flag("--no-ipopt", no_ipopt, "leave the Ipopt fallback off (it is on when built with Ipopt)");
  app.add_option("-o,--out", out_dir, "output folder (created if missing)")->capture_default_str();
  if (const auto code = sightline_tools::parse(app, argc, argv)) return *code;

  try {
    if (no_ipopt) s.ipopt_fallback = false;
    if (!scenario_file.empty()) s.scenario = sightline::load_scenario(scenario_file);
    sightline::Soak soak(s);
    fmt::print("soak: {} steps, seed {}, fault rate {}, budget {} us, Ipopt fallback {}\n", s.steps, s.seed,
               s.fault_rate, s.budget_us, s.ipopt_fallback ? "on" : "off");
    const sightline::SoakReport r = soak.run();
    const std::string md = sightline::soak_markdown(r);
    fmt::print("{}", md);
    for (const std::string& v : r.first_violations) fmt::print("violation: {}\n", v);
    const std::filesystem::path dir(out_dir);
    std::filesystem::create_directories(dir);
    write_file(dir / "soak.md", md);
    write_file(dir / "soak.csv", sightline::soak_csv(r));
    fmt::print("wrote {}/{{soak.md, soak.csv}}\n", dir.string());
    return r.total_violations() == 0 ? 0 : 1;
  } catch (const std::exception& e) {
    fmt::print(stderr, "sightline_soak: {}\n", e.what());
    return 3;
  }
}
