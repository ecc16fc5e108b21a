#pragma once
// The fuzz targets' bodies, shared by the libFuzzer binaries (fuzz_*.cpp, clang builds with
// -DSIGHTLINE_BUILD_FUZZERS=ON) and by test_fuzz_regressions (the default suite, any compiler),
// which replays the committed seed corpus and every input that ever broke a contract.
// Each function returns "" when the input kept the contract, else what was broken.
// docs/fuzzing.md describes the contracts and how to run the fuzzers.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <string>
#include <typeinfo>

#include <fmt/format.h>

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/sim/scenario.hpp"
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline_fuzz {

// ------------------------------------------------------------------ scenario files
/// Contract of parse_scenario on any text: it returns a scenario that validates and that
/// to_yaml/parse_scenario reproduce exactly, or it throws ScenarioError. Nothing else escapes.
inline std::string scenario_one_input(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  sightline::Scenario s;
  try {
    s = sightline::parse_scenario(text, "<fuzz>");
  } catch (const sightline::ScenarioError&) {
    return "";  // rejected with a message naming the key: the contract
  } catch (const std::exception& e) {
    return fmt::format("parse_scenario let a {} escape: {}", typeid(e).name(), e.what());
  } catch (...) {
    return "parse_scenario let a non-std exception escape";
  }
  try {
    s.validate();
    const std::string yaml = sightline::to_yaml(s);
    const std::string again = sightline::to_yaml(sightline::parse_scenario(yaml, "<round trip>"));
    if (again != yaml) return fmt::format("round trip changed the scenario:\n{}\n---\n{}", yaml, again);
  } catch (const std::exception& e) {
    return fmt::format("an accepted scenario failed validate() or its round trip: {}", e.what());
  }
  return "";
}

// ------------------------------------------------------------------ the solver's run-time setters
/// Reads the fuzzer's bytes as a program: operation codes and their numbers. Numbers are
/// mostly moderate (so the solver's real paths run), sometimes NaN, +-Inf, huge or any bit
/// pattern at all. Past the end every read gives 0.
class ByteReader {
 public:
  ByteReader(const std::uint8_t* data, std::size_t size) : p_(data), n_(size) {}
  [[nodiscard]] bool empty() const noexcept { return i_ >= n_; }
  std::uint8_t byte() noexcept { return i_ < n_ ? p_[i_++] : 0; }
  double number() noexcept {
    if (empty()) return 0.0;
    switch (byte() % 10) {
      case 0: return std::numeric_limits<double>::quiet_NaN();
      case 1: return std::numeric_limits<double>::infinity();
      case 2: return -std::numeric_limits<double>::infinity();
      case 3: {  // any 64-bit pattern: denormals, signalling NaNs, 1e308
        std::uint64_t bits = 0;
        for (int k = 0; k < 8; ++k) bits = (bits << 8) | byte();
        double v;
        std::memcpy(&v, &bits, sizeof v);
        return v;
      }
      case 4: return (byte() & 1 ? -1.0 : 1.0) * std::ldexp(1.0, byte() % 2048 - 1074);  // any magnitude
      default: {  // moderate: [-32.768, 32.767] in steps of 1e-3
        const auto hi = static_cast<std::uint16_t>(byte() << 8);
        return static_cast<std::int16_t>(hi | byte()) * 1e-3;
      }
    }
  }
  template <int N>
  sightline::Vector<N> vec() noexcept {
    sightline::Vector<N> v;
    for (int k = 0; k < N; ++k) v[k] = number();
    return v;
  }

 private:
  const std::uint8_t* p_;
  std::size_t n_;
  std::size_t i_ = 0;
};

/// Contract of the control step: whatever was set before (setters may reject a value with
/// InvalidArgument, which leaves the problem as it was), prepare() and feedback(x) throw
/// nothing; the command is finite and inside the input bounds in force; a non-finite x gives
/// the status invalid_input.
inline std::string solver_one_input(const std::uint8_t* data, std::size_t size) {
  using namespace sightline;
  using Solver = RtiSolver<PaperOcp>;
  ByteReader in(data, size);
  // First byte: the problem's shape (hard or soft obstacles, field of view, rate bounds, and
  // the paper's horizon N = 10 or a short N = 4 that makes more inputs per second).
  const std::uint8_t shape = in.byte();
  PaperProblemSettings ps;
  ps.ocp.horizon = (shape & 16) ? 4 : 10;
  if (shape & 1) ps.obstacles.mode = ConstraintMode::hard;
  if (shape & 2) ps.field_of_view.mode = (shape & 4) ? ConstraintMode::hard : ConstraintMode::soft;
  if (shape & 8) ps.ocp.du_max = QuadrotorModel::Input(5.0, 0.2, 0.2, 0.5);
  Solver rti(make_paper_ocp(ps));
  rti.ocp().term<NavigationCost>().set_reference(hover_state(Vector3(2.0, 0.0, 1.5)));
  QuadrotorModel::State x = hover_state(Vector3(0.0, 0.0, 1.0));

  int steps = 0;
  const auto step = [&]() -> std::string {
    ++steps;
    const char* phase = "feedback";
    try {
      const auto& s = rti.feedback(x);
      QuadrotorModel::Input lb, ub;
      rti.ocp().input_bounds(0, lb, ub);
      const std::string where = fmt::format("step {} (status {}, source {})", steps, to_string(s.status),
                                            to_string(s.source));
      if (!s.command.allFinite()) return fmt::format("{}: command not finite", where);
      if ((s.command.array() < lb.array()).any() || (s.command.array() > ub.array()).any())
        return fmt::format("{}: command outside the input bounds", where);
      if (!x.allFinite() && s.status != SolverStatus::invalid_input)
        return fmt::format("{}: non-finite state not reported as invalid_input", where);
      if (to_string(s.status) == "unknown" || to_string(s.source) == "unknown")
        return fmt::format("{}: status or source out of its enum", where);
      phase = "prepare";
      rti.prepare();
    } catch (const std::exception& e) {
      return fmt::format("step {}: {} threw {}: {}", steps, phase, typeid(e).name(), e.what());
    } catch (...) {
      return fmt::format("step {}: {} threw a non-std exception", steps, phase);
    }
    return "";
  };
  // A setter either applies the value or rejects it with InvalidArgument; nothing else.
  const auto set = [&](const char* what, auto&& f) -> std::string {
    try {
      f();
    } catch (const InvalidArgument&) {
    } catch (const std::exception& e) {
      return fmt::format("{} threw {} (not InvalidArgument): {}", what, typeid(e).name(), e.what());
    }
    return "";
  };
  const auto obstacle = [&] {
    Obstacle o;
    o.position = in.vec<3>();
    o.velocity = in.vec<3>();
    o.size = in.vec<3>();
    o.uncertainty = in.number();
    o.d_min = in.number();
    o.weight = in.number();
    return o;
  };

  constexpr int kMaxSteps = 16;  // bounds the time per input
  std::string bad;
  while (bad.empty() && !in.empty() && steps < kMaxSteps) {
    switch (in.byte() % 10) {
      case 0: x = in.vec<9>(); break;
      case 1: x.segment<3>(QuadrotorModel::kPx) = in.vec<3>(); break;  // a teleport
      case 2: {
        const int i = in.byte() % (kMaxObstacles + 2);  // also past the end: rejected
        bad = set("set_obstacle", [&] { rti.ocp().set_obstacle(i, obstacle()); });
        break;
      }
      case 3: bad = set("add_obstacle", [&] { rti.ocp().add_obstacle(obstacle()); }); break;
      case 4: rti.ocp().clear_obstacles(); break;
      case 5: {
        const auto r = in.vec<9>();
        bad = set("set_reference", [&] { rti.ocp().term<NavigationCost>().set_reference(r); });
        break;
      }
      case 6: {
        const int k = in.byte() % 13 - 1;  // -1 and N + 1 are out of range
        const auto r = in.vec<9>();
        bad = set("set_reference(k)", [&] { rti.ocp().term<NavigationCost>().set_reference(k, r); });
        break;
      }
      case 7: {
        const auto t = in.vec<3>();
        bad = set("set_target", [&] { rti.ocp().set_target(t); });
        break;
      }
      case 8: {
        const auto lb = in.vec<4>(), ub = in.vec<4>();
        bad = set("set_input_bounds", [&] { rti.ocp().set_input_bounds(lb, ub); });
        break;
      }
      default: bad = step(); break;
    }
  }
  if (bad.empty()) bad = step();  // every input reaches the solver at least once
  return bad;
}

}  // namespace sightline_fuzz
