#pragma once
// Many flights on all cores. Flight i of every row uses the seed Rng::derive(row seed, i), so
// rows are compared on the same goals, and each flight depends on its seed alone: the results
// (everything but compute times) are identical whatever the thread count or shard split.
// Protocol and the tables: docs/experiments.md.

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "sightline/sim/flight.hpp"
#include "sightline/sim/metrics.hpp"
#include "sightline/sim/scenario.hpp"

namespace sightline {

/// One row of a campaign: a label and the scenario every flight of the row flies.
struct CampaignRow {
  std::string label;
  Scenario scenario;
};

/// Where a campaign stands, for a progress line.
struct CampaignProgress {
  int done = 0;      ///< flights finished [-]
  int total = 0;     ///< flights of this shard [-]
  int row = 0;       ///< row of the flight started last (rows are flown in order)
  int failures = 0;  ///< finished flights that failed [-]
};

struct CampaignOptions {
  int flights = 500;     ///< flights per row [-]
  int threads = 0;       ///< worker threads; 0 = std::thread::hardware_concurrency()
  int shard_index = 1;   ///< this shard, 1..shard_count: flights i with i % shard_count == shard_index - 1
  int shard_count = 1;   ///< number of shards [-]
  /// Called from the calling thread about five times a second with (finished, total).
  std::function<void(int, int)> progress;
  /// The same with the current row and the failures so far; called instead of `progress` when set.
  std::function<void(const CampaignProgress&)> progress_report;
  /// Builds each flight's controller (on the worker threads, so it must be thread-safe);
  /// empty: the paper's NMPC.
  ControllerFactory controller;
};

/// The outcome of one flight (no per-step log: campaigns keep only the metrics).
struct FlightResult {
  int row = 0;
  int flight = 0;  ///< index within the row
  std::uint64_t seed = 0;
  FlightMetrics metrics{};
  std::array<std::vector<float>, kNumFlightPhases> compute_us;  ///< every step's compute time, by phase
  std::array<std::vector<float>, kNumFlightPhases> compute_cpu_us;  ///< the same steps' CPU time
  /// The compute times of the steps that re-solved for an emergency (controller.emergency), in
  /// any phase; their count is the flight's metrics.emergency_solves.
  std::vector<float> emergency_solve_us;
};

namespace detail {
/// Collects a campaign flight's compute times as its steps fly.
class ComputeTimes final : public FlightObserver {
 public:
  explicit ComputeTimes(FlightResult& r) : r_(r) {}
  void on_step(const StepRecord& s) override {
    r_.compute_us[static_cast<std::size_t>(s.phase)].push_back(static_cast<float>(s.compute_us));
    r_.compute_cpu_us[static_cast<std::size_t>(s.phase)].push_back(static_cast<float>(s.compute_cpu_us));
    if (s.emergency != EmergencyGuess::none) r_.emergency_solve_us.push_back(static_cast<float>(s.compute_us));
  }

 private:
  FlightResult& r_;
};
}  // namespace detail

/// Flies every (row, flight) of this shard; results ordered by row, then flight.
[[nodiscard]] inline std::vector<FlightResult> run_campaign(const std::vector<CampaignRow>& rows,
                                                            const CampaignOptions& o) {
  if (o.flights < 0) throw InvalidArgument("CampaignOptions.flights", fmt::format("{}", o.flights), "must be >= 0");
  if (o.shard_count < 1 || o.shard_index < 1 || o.shard_index > o.shard_count)
    throw InvalidArgument("CampaignOptions.shard", fmt::format("{}/{}", o.shard_index, o.shard_count),
                          "must be K/N with 1 <= K <= N");
  for (const CampaignRow& r : rows) r.scenario.validate();
  std::vector<FlightResult> jobs;
  for (int r = 0; r < static_cast<int>(rows.size()); ++r)
    for (int i = 0; i < o.flights; ++i)
      if (i % o.shard_count == o.shard_index - 1) {
        FlightResult j;
        j.row = r;
        j.flight = i;
        j.seed = Rng::derive(rows[static_cast<std::size_t>(r)].scenario.seed, static_cast<std::uint64_t>(i));
        jobs.push_back(std::move(j));
      }
  const int total = static_cast<int>(jobs.size());
  int threads = o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = std::max(1, std::min(threads, total));
  std::atomic<int> next{0}, done{0}, failures{0};
  std::atomic<bool> failed{false};
  std::vector<std::string> errors(static_cast<std::size_t>(threads));
  auto worker = [&](int w) {
    try {
      for (int k = next++; k < total && !failed; k = next++) {
        FlightResult& j = jobs[static_cast<std::size_t>(k)];
        const Scenario& scene = rows[static_cast<std::size_t>(j.row)].scenario;
        Flight flight = o.controller ? Flight(scene, j.seed, o.controller(scene)) : Flight(scene, j.seed);
        detail::ComputeTimes times(j);
        flight.add_observer(times);
        // The steps are not held: a flight costs 12 bytes a step (its compute times, twice).
        j.metrics = flight.run({.keep_steps = false}).metrics;
        if (j.metrics.failed()) ++failures;
        ++done;
      }
    } catch (const std::exception& e) {
      errors[static_cast<std::size_t>(w)] = e.what();
      failed = true;
    }
  };
  std::vector<std::thread> pool;
  for (int w = 0; w < threads; ++w) pool.emplace_back(worker, w);
  const auto report = [&] {
    if (o.progress_report) {
      const int started = std::clamp(next.load(), 1, std::max(1, total));
      const int row = total > 0 ? jobs[static_cast<std::size_t>(started - 1)].row : 0;
      o.progress_report({done.load(), total, row, failures.load()});
    } else if (o.progress) {
      o.progress(done, total);
    }
  };
  while ((o.progress || o.progress_report) && done < total && !failed) {
    report();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  for (std::thread& t : pool) t.join();
  for (const std::string& e : errors)
    if (!e.empty()) throw std::runtime_error("campaign flight failed: " + e);
  report();
  return jobs;
}

/// A row's aggregate: failure rate and the means over its flights.
struct RowSummary {
  int flights = 0;
  int failures = 0;
  double failure_rate_pct = 0.0;   ///< [%]
  double avg_pixel_error = 0.0;    ///< [px] mean over flights of each flight's mean
  double max_pixel_error = 0.0;    ///< [px] mean over flights of each flight's maximum
  double worst_pixel_error = 0.0;  ///< [px] the largest over all flights
  double avg_torque = 0.0;         ///< [N m]
  double avg_thrust_g = 0.0;       ///< [-]
  double min_clearance = kNoObstacle;  ///< [m] the smallest over all flights
  long fallbacks = 0;
  long failed_qps = 0;
  std::array<int, 6> by_reason{};  ///< failures by FailureReason
};

/// Summation in flight order, so that the numbers do not depend on the thread count.
[[nodiscard]] inline RowSummary summarize(const std::vector<FlightMetrics>& flights) {
  RowSummary s;
  s.flights = static_cast<int>(flights.size());
  for (const FlightMetrics& m : flights) {
    s.failures += m.failed();
    s.by_reason[static_cast<std::size_t>(m.failure)] += 1;
    s.avg_pixel_error += m.avg_pixel_error;
    s.max_pixel_error += m.max_pixel_error;
    s.worst_pixel_error = std::max(s.worst_pixel_error, m.max_pixel_error);
    s.avg_torque += m.avg_torque;
    s.avg_thrust_g += m.avg_thrust_g;
    s.min_clearance = std::min(s.min_clearance, m.min_clearance);
    s.fallbacks += m.fallback_count;
    s.failed_qps += m.failed_qp_count;
  }
  if (s.flights > 0) {
    const double n = s.flights;
    s.failure_rate_pct = 100.0 * s.failures / n;
    s.avg_pixel_error /= n;
    s.max_pixel_error /= n;
    s.avg_torque /= n;
    s.avg_thrust_g /= n;
  }
  return s;
}

/// Header of campaign_csv().
inline constexpr std::string_view kCampaignCsvHeader =
    "row,label,flight,seed,failed,failure,failure_time,steps,goals_reached,goals_given,avg_pixel_error,"
    "max_pixel_error,avg_torque,avg_thrust_g,min_clearance,fallbacks,failed_qps";

/// One line per flight, without compute times: byte-identical for the same seeds.
[[nodiscard]] inline std::string campaign_csv(const std::vector<CampaignRow>& rows,
                                              const std::vector<FlightResult>& results, bool header = true) {
  std::string o = header ? std::string(kCampaignCsvHeader) + "\n" : std::string();
  for (const FlightResult& r : results) {
    const FlightMetrics& m = r.metrics;
    o += fmt::format("{},{},{},{},{},{},{:.3f},{},{},{},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{},{}\n", r.row,
                     rows[static_cast<std::size_t>(r.row)].label, r.flight, r.seed, m.failed() ? 1 : 0,
                     to_string(m.failure), m.failed() ? m.failure_time : 0.0, m.steps, m.goals_reached,
                     m.goals_given, m.avg_pixel_error, m.max_pixel_error, m.avg_torque, m.avg_thrust_g,
                     m.min_clearance, m.fallback_count, m.failed_qp_count);
  }
  return o;
}

/// Pooled compute-time statistics of one row and phase over all its flights' steps.
[[nodiscard]] inline PhaseTiming pooled_timing(const std::vector<FlightResult>& results, int row, FlightPhase phase) {
  std::vector<double> all;
  for (const FlightResult& r : results)
    if (r.row == row)
      for (float us : r.compute_us[static_cast<std::size_t>(phase)]) all.push_back(us);
  return phase_timing(std::move(all));
}

}  // namespace sightline
