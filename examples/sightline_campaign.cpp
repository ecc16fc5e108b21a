// sightline_campaign: many flights on all cores; the paper's Tables I and II with our numbers
// beside the paper's. Output folder: flights.csv (one line per flight, byte-identical for the
// same seeds whatever the thread count), table.md (the same numbers as Markdown), timing.csv
// and timing.md (compute time per phase: these vary from run to run), compute_time.png,
// scenario.yaml (the scene flown), failures.md (each failed flight with the sightline_fly
// command that flies it again; row_K.yaml where a row differs from scenario.yaml otherwise
// than sightline_fly's flags can say).
// A large campaign can be split with --shard K/N and merged with --merge (docs/experiments.md).
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <sightline/sim/campaign.hpp>

#include "campaign_table.hpp"
#include "cli_checks.hpp"
#include "fly_options.hpp"
#include "write_file.hpp"

namespace {

using sightline_tools::markdown_table;
using sightline_tools::row_summaries;
using sightline_tools::table_rows;
using sightline_tools::write_file;

using namespace sightline;

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> f;
  std::stringstream ss(line);
  for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
  return f;
}

FailureReason reason_from(const std::string& s) {
  for (int r = 0; r < 6; ++r)
    if (to_string(static_cast<FailureReason>(r)) == s) return static_cast<FailureReason>(r);
  throw std::runtime_error(fmt::format("unknown failure reason '{}'", s));
}

/// flights.csv lines back into results (metrics only; no compute times). Every line's row
/// must be one of `rows`, with its label: a file of another table or scene is rejected,
/// naming the line, instead of being indexed out of range or tabled under the wrong label.
std::vector<FlightResult> read_flights(const std::vector<std::string>& files, const std::vector<CampaignRow>& rows) {
  std::vector<FlightResult> out;
  for (const std::string& path : files) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error(fmt::format("{}: cannot open", path));
    std::string line;
    std::getline(in, line);
    if (line != kCampaignCsvHeader) throw std::runtime_error(fmt::format("{}: not a sightline_campaign flights.csv", path));
    for (int n = 2; std::getline(in, line); ++n) {
      if (line.empty() || line == kCampaignCsvHeader) continue;  // a concatenated file's header
      const auto f = split(line);
      if (f.size() != 17) throw std::runtime_error(fmt::format("{}:{}: expected 17 fields", path, n));
      FlightResult r;
      r.row = std::stoi(f[0]);
      if (r.row < 0 || static_cast<std::size_t>(r.row) >= rows.size())
        throw std::runtime_error(fmt::format("{}:{}: row {} is outside this table's {} row(s) (merge with the "
                                             "--table and --scenario the file was flown with)",
                                             path, n, f[0], rows.size()));
      if (f[1] != rows[static_cast<std::size_t>(r.row)].label)
        throw std::runtime_error(fmt::format("{}:{}: row {} is '{}', but this table's row {} is '{}' (merge with the "
                                             "--table and --scenario the file was flown with)",
                                             path, n, r.row, f[1], r.row, rows[static_cast<std::size_t>(r.row)].label));
      r.flight = std::stoi(f[2]);
      r.seed = std::stoull(f[3]);
      FlightMetrics& m = r.metrics;
      m.failure = reason_from(f[5]);
      m.failure_time = std::stod(f[6]);
      m.steps = std::stoi(f[7]);
      m.goals_reached = std::stoi(f[8]);
      m.goals_given = std::stoi(f[9]);
      m.avg_pixel_error = std::stod(f[10]);
      m.max_pixel_error = std::stod(f[11]);
      m.avg_torque = std::stod(f[12]);
      m.avg_thrust_g = std::stod(f[13]);
      m.min_clearance = std::stod(f[14]);
      m.fallback_count = std::stoi(f[15]);
      m.failed_qp_count = std::stoi(f[16]);
      out.push_back(r);
    }
  }
  std::sort(out.begin(), out.end(),
            [](const FlightResult& a, const FlightResult& b) { return a.row != b.row ? a.row < b.row : a.flight < b.flight; });
  return out;
}

/// A row's steps, fallbacks and mean pixel error pooled over its flights, for tuning_warnings.
FlightMetrics row_metrics(int row, const std::vector<FlightResult>& results) {
  FlightMetrics m;
  double pixel_sum = 0.0;
  for (const FlightResult& f : results)
    if (f.row == row) {
      m.steps += f.metrics.steps;
      m.fallback_count += f.metrics.fallback_count;
      pixel_sum += f.metrics.avg_pixel_error * f.metrics.steps;
    }
  m.avg_pixel_error = m.steps > 0 ? pixel_sum / m.steps : 0.0;
  return m;
}

/// `text` as one shell word.
std::string shell_word(const std::string& text) {
  const auto safe = [](char c) {
    constexpr std::string_view kPlain = "_./-+=:,";
    return std::isalnum(static_cast<unsigned char>(c)) || kPlain.find(c) != std::string_view::npos;
  };
  const bool plain = !text.empty() && std::all_of(text.begin(), text.end(), safe);
  if (plain) return text;
  std::string q = "'";
  for (char c : text) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

/// How sightline_fly flies row `r`'s scenario: `-s scenario.yaml` plus the flags that turn the
/// base into the row (checked: the flags applied must give the row exactly), else `-s row_K.yaml`,
/// which is then written.
std::string fly_arguments(const Scenario& base, const CampaignRow& row, int r, const std::filesystem::path& dir) {
  const DynamicObstacleSettings &b = base.dynamic_obstacle, &d = row.scenario.dynamic_obstacle;
  sightline_tools::FlyOptions fo;
  std::string flags;
  if (d.enabled && (!b.enabled || d.delay != b.delay)) {
    fo.dynamic_delay = d.delay;
    flags += fmt::format(" --dynamic-delay {:g}", d.delay);
  }
  if (d.enabled && d.speed != b.speed) {
    fo.dynamic_speed = d.speed;
    flags += fmt::format(" --dynamic-speed {:g}", d.speed);
  }
  const std::string row_yaml = to_yaml(row.scenario);
  if (to_yaml(sightline_tools::apply_fly_options(base, fo, true)) == row_yaml)
    return fmt::format("-s {}{}", shell_word((dir / "scenario.yaml").string()), flags);
  const std::filesystem::path file = dir / fmt::format("row_{}.yaml", r);
  write_file(file, row_yaml);
  return fmt::format("-s {}", shell_word(file.string()));
}

/// failures.md: every failed flight, per row, with the command that flies it again.
std::string failures_markdown(const std::vector<CampaignRow>& rows, const std::vector<FlightResult>& results,
                              const std::vector<std::string>& fly_args, const std::string& fly) {
  std::string o = "Failed flights, each with the command that flies it again (sightline_fly --seed S: the flight's "
                  "own seed)\n";
  for (std::size_t r = 0; r < rows.size(); ++r) {
    std::string lines;
    int n = 0;
    for (const FlightResult& f : results)
      if (f.row == static_cast<int>(r) && f.metrics.failed()) {
        ++n;
        lines += fmt::format("| {} | {} | {} | {:.3f} | `{} {} --seed {}` |\n", f.flight, f.seed,
                             to_string(f.metrics.failure), f.metrics.failure_time, fly, fly_args[r], f.seed);
      }
    o += fmt::format("\n## Row {}: {} ({} failed)\n", r, rows[r].label, n);
    if (n > 0)
      o += "\n| flight | seed | failure | time [s] | replay |\n|---|---|---|---|---|\n" + lines;
  }
  return o;
}

/// --shard K/N: two integers written in digits, 1 <= K <= N, nothing else.
void parse_shard(const std::string& text, int& k, int& n) {
  const auto slash = text.find('/');
  const auto part = [&](const std::string& p) { return sightline_tools::whole_integer(p); };
  const std::optional<long long> a = slash == std::string::npos ? std::nullopt : part(text.substr(0, slash));
  const std::optional<long long> b = slash == std::string::npos ? std::nullopt : part(text.substr(slash + 1));
  if (!a || !b || *b < 1 || *b > 1000000 || *a < 1 || *a > *b)
    throw std::runtime_error(fmt::format("--shard {}: must be K/N with integers 1 <= K <= N <= 1000000", text));
  k = static_cast<int>(*a);
  n = static_cast<int>(*b);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Fly many closed-loop flights on all cores and print the paper's Table I or II\n"
               "(ours beside the paper's). Same seeds give byte-identical flights.csv and table.md\n"
               "whatever --threads or --shard."};
  std::string scenario_file, out_dir = "sightline_campaign", shard = "1/1", python = "/usr/bin/python3",
                             plot_script = SIGHTLINE_PLOT_SCRIPT;
  std::vector<std::string> merge;
  int flights = 500, threads = 0, table = 0;
  bool quiet = false, plots = false;
  app.add_option("-s,--scenario", scenario_file, "YAML scenario (default: the built-in paper scene)")
      ->check(CLI::ExistingFile);
  app.add_option("-n,--flights", flights, "flights per row")
      ->capture_default_str()
      ->check(sightline_tools::integer_at_least(0));
  app.add_option("-j,--threads", threads, "worker threads (0: all cores)")
      ->capture_default_str()
      ->check(sightline_tools::integer_at_least(0));
  app.add_option("--table", table, "rows of the paper's Table 1 or 2 (default: the scenario as one row)")
      ->check(CLI::IsMember({1, 2}));
  app.add_option("-o,--out", out_dir, "output folder")->capture_default_str();
  app.add_option("--shard", shard, "run slice K of N (flights i with i mod N = K-1)")->capture_default_str();
  app.add_option("--merge", merge, "instead of flying: merge these flights.csv files (e.g. of all shards)")
      ->check(CLI::ExistingFile);
  app.add_flag("-q,--quiet", quiet, "no progress line");
  app.add_flag("--plots", plots, "plot compute time per phase (compute_time.png)");
  app.add_option("--python", python, "Python interpreter with matplotlib")->capture_default_str();
  app.add_option("--plot-script", plot_script, "the plotting script")->capture_default_str();
  if (const auto code = sightline_tools::parse(app, argc, argv)) return *code;

  try {
    const Scenario base = scenario_file.empty() ? default_scenario() : load_scenario(scenario_file);
    std::vector<CampaignRow> rows = table ? table_rows(base, table) : std::vector<CampaignRow>{{base.name, base}};
    sightline_tools::csv_safe_labels(rows);
    CampaignOptions o;
    o.flights = flights;
    o.threads = threads;
    parse_shard(shard, o.shard_index, o.shard_count);
    const std::filesystem::path dir(out_dir);
    std::filesystem::create_directories(dir);

    std::vector<FlightResult> results;
    bool plot_failed = false;
    if (!merge.empty()) {
      results = read_flights(merge, rows);
    } else {
      const auto t0 = std::chrono::steady_clock::now();
      if (!quiet)
        o.progress_report = [t0, &rows](const CampaignProgress& p) {
          const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          const double rate = s > 0.0 ? p.done / s : 0.0;
          const double eta = rate > 0.0 ? (p.total - p.done) / rate : 0.0;
          // Padded to the longest label so that a shorter one overwrites it on the same line.
          std::size_t width = 0;
          for (const CampaignRow& r : rows) width = std::max(width, r.label.size());
          fmt::print(stderr,
                     "\r[{:>6}/{:<6}] {:5.1f} %  row {}/{} {:<{}}  failed {}  {:6.1f} flights/s  elapsed {:5.0f} s  "
                     "eta {:5.0f} s ",
                     p.done, p.total, p.total ? 100.0 * p.done / p.total : 100.0, p.row + 1, rows.size(),
                     rows[static_cast<std::size_t>(p.row)].label, width, p.failures, rate, s, eta);
          if (p.done == p.total) fmt::print(stderr, "\n");
        };
      // Legal but suspicious tunings show in each row's first flight (stderr, not errors).
      for (const CampaignRow& r : rows)
        for (const std::string& w : preflight_warnings(r.scenario, Rng::derive(r.scenario.seed, 0)))
          fmt::print(stderr, "warning: row '{}': {}\n", r.label, w);
      results = run_campaign(rows, o);
    }
    write_file(dir / "flights.csv", campaign_csv(rows, results));
    const std::vector<RowSummary> sums = row_summaries(rows.size(), results);
    std::string md = markdown_table(rows, sums, table, base);
    if (o.shard_count > 1 && merge.empty())
      md += fmt::format("\nShard {}/{} only: merge all shards' flights.csv with --merge for the table.\n",
                        o.shard_index, o.shard_count);
    for (std::size_t r = 0; r < rows.size(); ++r)
      for (const std::string& w : tuning_warnings(rows[r].scenario, row_metrics(static_cast<int>(r), results)))
        fmt::print(stderr, "warning: row '{}': {}\n", rows[r].label, w);
    int failed_flights = 0;
    for (const FlightResult& f : results) failed_flights += f.metrics.failed();
    md += fmt::format("\n{} failed flight(s), each with the command that flies it again: failures.md\n",
                      failed_flights);
    write_file(dir / "table.md", md);
    fmt::print("{}\n", md);
    // The scene flown, and how sightline_fly replays each failed flight of it.
    write_file(dir / "scenario.yaml", to_yaml(base));
    std::vector<std::string> fly_args;
    for (std::size_t r = 0; r < rows.size(); ++r)
      fly_args.push_back(fly_arguments(base, rows[r], static_cast<int>(r), dir));
    const std::filesystem::path here = std::filesystem::path(argv[0]).parent_path();
    const std::string fly = !here.empty() && std::filesystem::exists(here / "sightline_fly")
                                ? shell_word((here / "sightline_fly").string())
                                : std::string("sightline_fly");
    write_file(dir / "failures.md", failures_markdown(rows, results, fly_args, fly));

    if (merge.empty()) {  // compute times exist only for flights flown in this run
      // Wall time includes whatever the operating system gave other threads (a loaded machine's
      // time slices); the thread's CPU time is the controller's own work. A step "misses its
      // period" when either exceeds the control period.
      std::string csv = "row,label,phase,clock,steps,mean_us,p1_us,median_us,p99_us,max_us,over_period\n";
      std::string tmd = "Compute time per step [us] (prepare + feedback), by phase: median / p99 / max of the wall "
                        "time, then the p99 / max of the thread's CPU time; the steps whose wall or CPU time "
                        "exceeded the control period\n\n"
                        "| row | planning | steady | emergency | CPU p99 / max | over the period (wall / CPU) |\n"
                        "|---|---|---|---|---|---|\n";
      for (std::size_t r = 0; r < rows.size(); ++r) {
        const double period_us = 1e6 * rows[r].scenario.controller.control_period;
        tmd += fmt::format("| {} |", rows[r].label);
        long over_wall = 0, over_cpu = 0;
        std::vector<double> cpu_all;
        for (int p = 0; p < kNumFlightPhases; ++p) {
          for (int clock = 0; clock < 2; ++clock) {
            std::vector<double> all;
            for (const FlightResult& f : results)
              if (f.row == static_cast<int>(r))
                for (float us : (clock == 0 ? f.compute_us : f.compute_cpu_us)[static_cast<std::size_t>(p)])
                  all.push_back(us);
            const long over = std::count_if(all.begin(), all.end(), [&](double us) { return us > period_us; });
            (clock == 0 ? over_wall : over_cpu) += over;
            if (clock == 1) cpu_all.insert(cpu_all.end(), all.begin(), all.end());
            std::vector<double> copy = all;
            const double p1 = percentile(copy, 0.01);
            const PhaseTiming t = phase_timing(std::move(all));
            csv += fmt::format("{},{},{},{},{},{:.1f},{:.1f},{:.1f},{:.1f},{:.1f},{}\n", r, rows[r].label,
                               to_string(static_cast<FlightPhase>(p)), clock == 0 ? "wall" : "cpu", t.steps,
                               t.mean_us, p1, t.median_us, t.p99_us, t.max_us, over);
            if (clock == 0)
              tmd += t.steps ? fmt::format(" {:.0f} / {:.0f} / {:.0f} |", t.median_us, t.p99_us, t.max_us) : " - |";
          }
        }
        const PhaseTiming cpu = phase_timing(std::move(cpu_all));
        tmd += fmt::format(" {:.0f} / {:.0f} | {} / {} |\n", cpu.p99_us, cpu.max_us, over_wall, over_cpu);
      }
      // The emergency re-solves (controller.emergency), whatever their phase: how many steps and
      // what they cost. Only when some were flown, so default campaigns write what they wrote.
      std::string resolves;
      for (std::size_t r = 0; r < rows.size(); ++r) {
        std::vector<double> all;
        for (const FlightResult& f : results)
          if (f.row == static_cast<int>(r))
            for (float us : f.emergency_solve_us) all.push_back(us);
        if (all.empty()) continue;
        const PhaseTiming t = phase_timing(std::move(all));
        resolves += fmt::format("| {} | {} | {:.0f} / {:.0f} / {:.0f} |\n", rows[r].label, t.steps, t.median_us,
                                t.p99_us, t.max_us);
      }
      if (!resolves.empty())
        tmd += "\nEmergency re-solves (controller.emergency), steps and compute time [us]: median / p99 / max\n\n"
               "| row | steps | compute |\n|---|---|---|\n" + resolves;
      write_file(dir / "timing.csv", csv);
      write_file(dir / "timing.md", tmd);
      fmt::print("{}\n", tmd);
      if (plots) {
        const std::string cmd = fmt::format("\"{}\" \"{}\" --campaign \"{}\"", python, plot_script, dir.string());
        if (std::system(cmd.c_str()) != 0) {
          fmt::print(stderr, "plotting failed: {}\n", cmd);
          plot_failed = true;
        }
      }
    }
    fmt::print("wrote {}/flights.csv, table.md, failures.md, scenario.yaml{}\n", dir.string(),
               merge.empty() ? ", timing.csv, timing.md" : "");
    return plot_failed ? 2 : 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "sightline_campaign: {}\n", e.what());
    return 3;
  }
}
