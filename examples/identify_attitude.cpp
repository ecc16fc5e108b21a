// sightline_identify_attitude: identifies the closed attitude loop (the plant and its attitude
// controller at 1 kHz, hover thrust) from step responses and fits the NMPC's first-order model
// (tau, k) and a second-order one (wn, zeta, k) per axis, by least squares
// (sim/attitude_identification.hpp). Prints the fits and, with --yaml, writes the first-order
// roll and pitch constants as a partial scenario (controller.attitude_model) for -s.
#include <algorithm>
#include <cmath>
#include <exception>
#include <span>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <sightline/sim/attitude_identification.hpp>
#include <sightline/sim/scenario.hpp>

#include "cli_checks.hpp"
#include "write_file.hpp"

namespace {

using sightline::AttitudeAxis;
using sightline::StepResponse;

struct AxisFits {
  sightline::FirstOrderFit first;
  sightline::SecondOrderFit second;
};

// Fits one axis per amplitude and over all amplitudes, printing one table row each.
AxisFits identify(const sightline::Scenario& s, AttitudeAxis axis, const std::vector<double>& amplitudes,
                  double duration) {
  std::vector<StepResponse> all;
  const char* unit = axis == AttitudeAxis::yaw_rate ? "rad/s" : "rad";
  for (const double a : amplitudes) {
    all.push_back(sightline::record_step_response(s.vehicle.params, s.vehicle.attitude, axis, a, duration,
                                                  s.durations.plant_dt));
    const std::span<const StepResponse> one(&all.back(), 1);
    const auto f1 = sightline::fit_first_order(one);
    const auto f2 = sightline::fit_second_order(one);
    fmt::print("| {} | {:+.2f} {} | {:.4f} | {:.4f} | {:.2f} | {:.3f} | {:.3f} | {:.4f} | {:.2f} |\n",
               sightline::to_string(axis), a, unit, f1.tau, f1.gain, 100.0 * f1.rms / f1.gain,
               f2.natural_frequency, f2.damping, f2.gain, 100.0 * f2.rms / f2.gain);
  }
  AxisFits f{sightline::fit_first_order(all), sightline::fit_second_order(all)};
  fmt::print("| {} | all {} | **{:.4f}** | **{:.4f}** | {:.2f} | **{:.3f}** | **{:.3f}** | **{:.4f}** | {:.2f} |\n",
             sightline::to_string(axis), amplitudes.size(), f.first.tau, f.first.gain,
             100.0 * f.first.rms / f.first.gain, f.second.natural_frequency, f.second.damping, f.second.gain,
             100.0 * f.second.rms / f.second.gain);
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Identify the closed attitude loop (plant + attitude controller) from roll, pitch and yaw-rate\n"
               "steps at hover thrust, up to the scenario's input bounds: least-squares first-order (tau, k) and\n"
               "second-order (wn, zeta, k) fits per amplitude and over all amplitudes of an axis."};
  std::string scenario_file, yaml_file;
  double duration = 1.0;
  app.add_option("-s,--scenario", scenario_file, "YAML scenario: its vehicle, attitude gains and input bounds")
      ->check(CLI::ExistingFile);
  app.add_option("--duration", duration, "[s] length of each roll/pitch step (yaw-rate steps: twice it)")
      ->capture_default_str()
      ->check(sightline_tools::finite_number(0.05, 60.0));
  app.add_option("--yaml", yaml_file,
                 "write the fitted first-order roll/pitch constants as a partial scenario (controller.attitude_model)");
  if (const auto code = sightline_tools::parse(app, argc, argv)) return *code;
  try {
    const sightline::Scenario s =
        scenario_file.empty() ? sightline::default_scenario() : sightline::load_scenario(scenario_file);
    s.validate();
    // Steps of 1/4, 1/2, 3/4 and all of the input bound, both signs.
    const auto steps = [](double bound) {
      std::vector<double> a;
      for (const double f : {0.25, 0.5, 0.75, 1.0}) {
        a.push_back(f * bound);
        a.push_back(-f * bound);
      }
      return a;
    };
    const auto bound = [&](int i) { return std::min(std::abs(s.controller.u_lb[i]), std::abs(s.controller.u_ub[i])); };
    fmt::print("Closed attitude loop of scenario '{}' at hover thrust, controller every {} s; RMS as % of the "
               "fitted final value.\n\n",
               s.name, s.durations.plant_dt);
    fmt::print("| axis | step | tau [s] | k | RMS [%] | wn [rad/s] | zeta | k | RMS [%] |\n");
    fmt::print("|---|---|---|---|---|---|---|---|---|\n");
    const AxisFits roll = identify(s, AttitudeAxis::roll, steps(bound(1)), duration);
    const AxisFits pitch = identify(s, AttitudeAxis::pitch, steps(bound(2)), duration);
    identify(s, AttitudeAxis::yaw_rate, steps(bound(3)), 2.0 * duration);
    const sightline::AttitudeModelTuning paper{};
    const sightline::AttitudeModelTuning& now = s.controller.attitude_model;
    fmt::print("\nThe NMPC's model now: tau_roll {}, tau_pitch {}, k_roll {}, k_pitch {}.\n", now.tau_roll,
               now.tau_pitch, now.k_roll, now.k_pitch);
    const std::string yaml = fmt::format(
        "# The closed attitude loop's first-order fit (sightline_identify_attitude{}); the reference's\n"
        "# model is tau {} s, k {}.\n"
        "controller:\n"
        "  attitude_model: {{tau_roll: {:.4f}, tau_pitch: {:.4f}, k_roll: {:.4f}, k_pitch: {:.4f}}}\n",
        scenario_file.empty() ? "" : " -s " + scenario_file, paper.tau_roll, paper.k_roll, roll.first.tau,
        pitch.first.tau, roll.first.gain, pitch.first.gain);
    fmt::print("Identified (first order, all amplitudes):\n{}", yaml);
    if (!yaml_file.empty()) {
      sightline_tools::write_file(yaml_file, yaml);
      fmt::print("wrote {}\n", yaml_file);
    }
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "sightline_identify_attitude: {}\n", e.what());
    return 3;
  }
}
