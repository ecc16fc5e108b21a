#pragma once
// Identification of the closed attitude loop (plant + attitude controller) from step
// responses: record a roll, pitch or yaw-rate step at hover thrust, then fit by least squares a
// first-order model (the NMPC's, QuadrotorModel: tau, k) or a second-order one (natural
// frequency, damping, gain). Offline code: it allocates. The tool is
// examples/identify_attitude.cpp; the method and the figures: docs/plant.md.

#include <algorithm>
#include <cmath>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "sightline/core/error.hpp"
#include "sightline/core/types.hpp"
#include "sightline/sim/attitude_controller.hpp"
#include "sightline/sim/multirotor_plant.hpp"

namespace sightline {

/// The response axis of a step experiment.
enum class AttitudeAxis {
  roll,      ///< roll command [rad] -> roll angle [rad]
  pitch,     ///< pitch command [rad] -> pitch angle [rad]
  yaw_rate,  ///< yaw-rate command [rad/s] -> body z rate [rad/s] (level: the yaw rate)
};

[[nodiscard]] constexpr std::string_view to_string(AttitudeAxis a) noexcept {
  switch (a) {
    case AttitudeAxis::roll: return "roll";
    case AttitudeAxis::pitch: return "pitch";
    case AttitudeAxis::yaw_rate: return "yaw_rate";
  }
  return "unknown";
}

/// One recorded step: the command jumps from 0 to `amplitude` at t = 0 and is held;
/// `response[i]` is the axis' output at t = i dt (response[0] the value before the step).
struct StepResponse {
  AttitudeAxis axis = AttitudeAxis::roll;
  double amplitude = 0.0;  ///< [rad] or [rad/s] the command step
  double dt = 1e-3;        ///< [s] sample period
  std::vector<double> response;
};

/// Steps the plant's closed attitude loop: hover at rest, level, rotors at the hover speed;
/// the command (t = g, the step on `axis`, 0 elsewhere) through the attitude controller every
/// `dt` (the flight loop's 1 kHz by default) for `duration` [s]. Throws InvalidArgument on a
/// non-positive dt or duration, or a non-finite amplitude.
[[nodiscard]] inline StepResponse record_step_response(const MultirotorParams& vehicle,
                                                       const AttitudeControllerParams& gains, AttitudeAxis axis,
                                                       double amplitude, double duration, double dt = 1e-3) {
  check::finite("record_step_response.amplitude", amplitude);
  check::positive("record_step_response.duration", duration);
  check::positive("record_step_response.dt", dt);
  MultirotorPlant plant(vehicle, dt);
  const AttitudeController controller(vehicle, gains);
  plant.reset(plant.hover_state(Vector3::Zero()));
  AttitudeController::Command u(kGravity, 0.0, 0.0, 0.0);
  u(1 + static_cast<int>(axis)) = amplitude;
  const auto output = [&] {
    return axis == AttitudeAxis::yaw_rate ? plant.body_rates().z() : plant.euler_zyx()(static_cast<int>(axis));
  };
  StepResponse r;
  r.axis = axis;
  r.amplitude = amplitude;
  r.dt = dt;
  const auto n = static_cast<std::size_t>(std::lround(duration / dt));
  r.response.reserve(n + 1);
  r.response.push_back(output());
  for (std::size_t i = 0; i < n; ++i) {
    plant.step(controller.compute(u, plant.attitude(), plant.body_rates()).rotor_speed_commands, dt);
    r.response.push_back(output());
  }
  return r;
}

/// y(t) = gain amplitude (1 - exp(-t / tau)): the NMPC model's step from rest.
struct FirstOrderFit {
  double tau = 0.0;   ///< [s]
  double gain = 0.0;  ///< [-] final value / command
  /// [-] RMS of (y - model) / amplitude over every sample of the fitted responses: the
  /// residual per unit command (divide by gain for a fraction of the final value)
  double rms = 0.0;
};

/// y'' + 2 zeta wn y' + wn^2 y = gain wn^2 amplitude, from rest.
struct SecondOrderFit {
  double natural_frequency = 0.0;  ///< wn [rad/s]
  double damping = 0.0;            ///< zeta [-]
  double gain = 0.0;               ///< [-]
  double rms = 0.0;                ///< [-] as FirstOrderFit::rms
};

/// The unit first-order step response at t [s].
[[nodiscard]] inline double first_order_step(double tau, double t) { return 1.0 - std::exp(-t / tau); }

/// The unit second-order step response at t [s] (closed form; under-, critically and
/// over-damped).
[[nodiscard]] inline double second_order_step(double wn, double zeta, double t) {
  if (std::abs(zeta - 1.0) < 1e-7) return 1.0 - std::exp(-wn * t) * (1.0 + wn * t);
  if (zeta < 1.0) {
    const double wd = wn * std::sqrt(1.0 - zeta * zeta);
    return 1.0 - std::exp(-zeta * wn * t) * (std::cos(wd * t) + zeta * wn / wd * std::sin(wd * t));
  }
  const double s = std::sqrt(zeta * zeta - 1.0);
  const double p1 = -wn * (zeta - s), p2 = -wn * (zeta + s);  // slow and fast pole
  return 1.0 + (p2 * std::exp(p1 * t) - p1 * std::exp(p2 * t)) / (p1 - p2);
}

namespace detail {

inline void check_responses(std::span<const StepResponse> responses) {
  if (responses.empty()) throw InvalidArgument("fit.responses", "0 responses", "must not be empty");
  for (std::size_t i = 0; i < responses.size(); ++i) {
    const StepResponse& r = responses[i];
    const std::string field = fmt::format("fit.responses[{}]", i);
    if (r.axis != responses[0].axis)
      throw InvalidArgument(field + ".axis", std::string(to_string(r.axis)),
                            fmt::format("must be responses[0]'s, {}", to_string(responses[0].axis)));
    if (!(std::abs(r.amplitude) > 0.0) || !std::isfinite(r.amplitude))
      throw InvalidArgument(field + ".amplitude", fmt::format("{}", r.amplitude), "must be finite and non-zero");
    check::positive(field + ".dt", r.dt);
    if (r.response.size() < 3)
      throw InvalidArgument(field + ".response", fmt::format("{} samples", r.response.size()), "must have >= 3");
    for (std::size_t k = 0; k < r.response.size(); ++k)
      if (!std::isfinite(r.response[k]))
        throw InvalidArgument(fmt::format("{}.response[{}]", field, k), fmt::format("{}", r.response[k]),
                              "must be finite");
  }
}

// For a unit response shape g(t), the least-squares gain over every response (each normalised by
// its amplitude) and the RMS residual per unit command.
template <class Shape>
void fit_gain(std::span<const StepResponse> responses, const Shape& g, double& gain, double& rms) {
  double gy = 0.0, gg = 0.0;
  std::size_t n = 0;
  for (const StepResponse& r : responses)
    for (std::size_t k = 0; k < r.response.size(); ++k) {
      const double m = g(static_cast<double>(k) * r.dt);
      gy += m * r.response[k] / r.amplitude;
      gg += m * m;
      ++n;
    }
  gain = gg > 0.0 ? gy / gg : 0.0;
  // The residual summed directly, not as yy - gain gy: that cancels to noise for a good fit.
  double ee = 0.0;
  for (const StepResponse& r : responses)
    for (std::size_t k = 0; k < r.response.size(); ++k) {
      const double e = r.response[k] / r.amplitude - gain * g(static_cast<double>(k) * r.dt);
      ee += e * e;
    }
  rms = std::sqrt(ee / static_cast<double>(n));
}

}  // namespace detail

/// Least squares over (tau, gain) on every response (one axis, any amplitudes): the gain in
/// closed form for each tau, tau by a log-spaced scan of [1 ms, 10 s] refined by golden section.
/// Throws InvalidArgument on an empty set, mixed axes, a zero amplitude or a non-finite sample.
[[nodiscard]] inline FirstOrderFit fit_first_order(std::span<const StepResponse> responses) {
  detail::check_responses(responses);
  const auto cost = [&](double log_tau) {
    FirstOrderFit f;
    f.tau = std::exp(log_tau);
    detail::fit_gain(responses, [&](double t) { return first_order_step(f.tau, t); }, f.gain, f.rms);
    return f;
  };
  constexpr int kScan = 200;
  const double lo = std::log(1e-3), hi = std::log(10.0), step = (hi - lo) / kScan;
  int best = 0;
  double best_rms = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= kScan; ++i)
    if (const double r = cost(lo + i * step).rms; r < best_rms) {
      best_rms = r;
      best = i;
    }
  double a = lo + std::max(0, best - 1) * step, b = lo + std::min(kScan, best + 1) * step;
  const double phi = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - phi * (b - a), d = a + phi * (b - a);
  double fc = cost(c).rms, fd = cost(d).rms;
  for (int it = 0; it < 100 && b - a > 1e-12; ++it) {
    if (fc < fd) {
      b = d;
      d = c;
      fd = fc;
      c = b - phi * (b - a);
      fc = cost(c).rms;
    } else {
      a = c;
      c = d;
      fc = fd;
      d = a + phi * (b - a);
      fd = cost(d).rms;
    }
  }
  return cost(0.5 * (a + b));
}

/// Least squares over (wn, zeta, gain) on every response: the gain in closed form, (log wn,
/// log zeta) by a 25 x 25 grid over wn in [1, 300] rad/s and zeta in [0.1, 10] refined by a
/// compass search. Throws as fit_first_order().
[[nodiscard]] inline SecondOrderFit fit_second_order(std::span<const StepResponse> responses) {
  detail::check_responses(responses);
  const auto cost = [&](double log_wn, double log_zeta) {
    SecondOrderFit f;
    f.natural_frequency = std::exp(log_wn);
    f.damping = std::exp(log_zeta);
    detail::fit_gain(
        responses, [&](double t) { return second_order_step(f.natural_frequency, f.damping, t); }, f.gain, f.rms);
    return f;
  };
  constexpr int kScan = 24;
  const double w_lo = std::log(1.0), w_hi = std::log(300.0), z_lo = std::log(0.1), z_hi = std::log(10.0);
  const double dw = (w_hi - w_lo) / kScan, dz = (z_hi - z_lo) / kScan;
  double w = w_lo, z = z_lo, best = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= kScan; ++i)
    for (int j = 0; j <= kScan; ++j)
      if (const double r = cost(w_lo + i * dw, z_lo + j * dz).rms; r < best) {
        best = r;
        w = w_lo + i * dw;
        z = z_lo + j * dz;
      }
  // Compass search on the grid's best point: try the four neighbours, halve the step when none
  // is better.
  double sw = dw, sz = dz;
  for (int it = 0; it < 100000 && (sw > 1e-9 || sz > 1e-9); ++it) {
    bool moved = false;
    for (const auto& [ow, oz] : {std::pair{sw, 0.0}, std::pair{-sw, 0.0}, std::pair{0.0, sz}, std::pair{0.0, -sz}})
      if (const double r = cost(w + ow, z + oz).rms; r < best) {
        best = r;
        w += ow;
        z += oz;
        moved = true;
        break;
      }
    if (!moved) {
      sw *= 0.5;
      sz *= 0.5;
    }
  }
  return cost(w, z);
}

/// The RMS of (y - model) / amplitude over one response: how well a fit reproduces it.
[[nodiscard]] inline double fit_residual(const FirstOrderFit& f, const StepResponse& r) {
  double s = 0.0;
  for (std::size_t k = 0; k < r.response.size(); ++k) {
    const double e = r.response[k] / r.amplitude - f.gain * first_order_step(f.tau, static_cast<double>(k) * r.dt);
    s += e * e;
  }
  return std::sqrt(s / static_cast<double>(r.response.size()));
}
[[nodiscard]] inline double fit_residual(const SecondOrderFit& f, const StepResponse& r) {
  double s = 0.0;
  for (std::size_t k = 0; k < r.response.size(); ++k) {
    const double e = r.response[k] / r.amplitude -
                     f.gain * second_order_step(f.natural_frequency, f.damping, static_cast<double>(k) * r.dt);
    s += e * e;
  }
  return std::sqrt(s / static_cast<double>(r.response.size()));
}

}  // namespace sightline
