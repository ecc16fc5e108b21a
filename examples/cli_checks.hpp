#pragma once
// The tools' command-line numbers through one checked path (docs/reliability.md, "The tools"):
// a value is rejected unless it is a finite number, or an integer written in decimal digits,
// inside a range stated in plain words; and one exit-code convention, printed in every --help:
// 0 ok, 1 a flight (or the soak) failed, 2 plotting failed, 3 bad input.
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <optional>
#include <string>
#include <system_error>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

namespace sightline_tools {

inline constexpr const char* kExitCodes =
    "Exit codes: 0 ok; 1 a flight (the soak: a check) failed; 2 plotting failed; 3 bad input (an option, a "
    "file or a value).";

/// The whole of `s` as a double (strtod: also "nan", "inf"), or nothing.
inline std::optional<double> whole_double(const std::string& s) {
  if (s.empty()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size()) return std::nullopt;
  return v;
}

/// The whole of `s` as a decimal integer (digits, a leading minus), or nothing.
inline std::optional<long long> whole_integer(const std::string& s) {
  long long v = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || p != s.data() + s.size()) return std::nullopt;
  return v;
}

/// A finite number in [lo, hi] (or (lo, hi] when `open_low`).
inline CLI::Validator finite_number(double lo, double hi = HUGE_VAL, bool open_low = false) {
  std::string range = hi == HUGE_VAL ? fmt::format("{} {}", open_low ? ">" : ">=", lo)
                                     : fmt::format("in {}{}, {}]", open_low ? "(" : "[", lo, hi);
  return CLI::Validator(
      [lo, hi, open_low, range](std::string& s) -> std::string {
        const std::optional<double> v = whole_double(s);
        if (!v || !std::isfinite(*v)) return fmt::format("{} is not a finite number (must be {})", s, range);
        if ((open_low ? !(*v > lo) : !(*v >= lo)) || !(*v <= hi)) return fmt::format("{} must be {}", s, range);
        return {};
      },
      "NUMBER " + range);
}

/// An integer >= lo written in decimal digits (so a seed cannot wrap from -1 to 2^64 - 1).
inline CLI::Validator integer_at_least(long long lo) {
  return CLI::Validator(
      [lo](std::string& s) -> std::string {
        const std::optional<long long> v = whole_integer(s);
        if (!v) return fmt::format("{} is not an integer (must be >= {})", s, lo);
        if (*v < lo) return fmt::format("{} must be >= {}", s, lo);
        return {};
      },
      fmt::format("INT >= {}", lo));
}

/// A seed: an integer in [0, 2^64 - 1] written in decimal digits. The flights of a campaign use
/// the whole range (Rng::derive), so that each can be flown again with sightline_fly --seed.
inline CLI::Validator seed_number() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        if (const std::optional<long long> v = whole_integer(s); v && *v < 0) return fmt::format("{} must be >= 0", s);
        std::uint64_t u = 0;
        const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), u);
        if (ec != std::errc{} || p != s.data() + s.size() || s.empty())
          return fmt::format("{} is not an integer in [0, {}]", s, std::numeric_limits<std::uint64_t>::max());
        return {};
      },
      "INT in [0, 2^64 - 1]");
}

/// Parses the command line. Returns the exit code when the tool should stop: 0 after --help,
/// 3 (bad input) after any parse or validation error, which CLI11 prints naming the option;
/// nothing when the tool should go on. Adds the exit codes to --help.
inline std::optional<int> parse(CLI::App& app, int argc, char** argv) {
  app.footer(kExitCodes);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 3;
  }
  return std::nullopt;
}

}  // namespace sightline_tools
