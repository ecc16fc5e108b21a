#pragma once
// Shared by the benchmark binaries: heap-allocation counting, the benchmark scenario (the
// quick start's problem with 0..8 obstacles and any horizon), pre-recorded closed-loop flights
// and per-sample statistics. Include it FIRST, before anything that pulls in Eigen, and in
// exactly one translation unit per binary (it defines the global operator new).
//
// Allocation counting, as in tests/support/allocation_counter.hpp, on the same heap hooks
// (tests/support/heap_hooks.hpp: operator new, malloc, calloc, realloc), with one difference:
// EIGEN_RUNTIME_NO_MALLOC is defined and eigen_assert is routed to a counter, but here only
// Eigen's heap check is kept.
// Every other eigen_assert (index and size checks) stays compiled out as in any Release build,
// so the timed code is the code a user gets.

#define EIGEN_RUNTIME_NO_MALLOC
#include <atomic>
#include <string_view>

namespace sightline_bench {
inline std::atomic<long> g_eigen_heap{0};  ///< Eigen allocations seen while forbidden
/// True only for the assertion in Eigen's check_that_malloc_is_allowed().
constexpr bool is_heap_check(std::string_view expr) { return expr.find("heap allocation is forbidden") != expr.npos; }
inline void eigen_heap_allocation() { ++g_eigen_heap; }
}  // namespace sightline_bench

#define eigen_assert(x)                                                          \
  do {                                                                           \
    if constexpr (::sightline_bench::is_heap_check(#x)) {                        \
      if (!(x)) ::sightline_bench::eigen_heap_allocation();                      \
    }                                                                            \
  } while (false)

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <map>
#include <new>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <sightline/sightline.hpp>

#include "support/heap_hooks.hpp"  // operator new, malloc, calloc, realloc: counted

namespace sightline_bench {

using namespace sightline;
using M = QuadrotorModel;
using Solver = RtiSolver<PaperOcp>;
using Clock = std::chrono::steady_clock;

inline double us_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::micro>(b - a).count();
}

/// Share of a run's wall time during which this thread was on a CPU. Below ~0.99 something
/// else ran on the core (another build, say): the timings of that run are not clean.
class CpuShare {
 public:
  CpuShare() : wall0_(Clock::now()), cpu0_(thread_cpu_s()) {}
  [[nodiscard]] double value() const {
    const double wall = 1e-6 * us_between(wall0_, Clock::now());
    return wall > 0.0 ? (thread_cpu_s() - cpu0_) / wall : 1.0;
  }
  void report(benchmark::State& st) const { st.counters["cpu_share"] = value(); }

 private:
  static double thread_cpu_s() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  }
  Clock::time_point wall0_;
  double cpu0_;
};

/// Evicts the caches' contents (code and data): reads one byte of every 64-byte line of a
/// buffer larger than any last-level cache (256 MB, allocated and written once). For the runs
/// measured from cold caches.
class CacheEvictor {
 public:
  CacheEvictor() : buf_(kBytes, 1) {}
  void operator()() const {
    unsigned sum = 0;
    for (std::size_t i = 0; i < buf_.size(); i += 64) sum += buf_[i];
    benchmark::DoNotOptimize(sum);
  }

 private:
  static constexpr std::size_t kBytes = std::size_t{256} << 20;
  std::vector<unsigned char> buf_;
};

/// Counts heap allocations (Eigen's and operator new's) between start() and stop().
class AllocationCounter {
 public:
  void start() {
    eigen0_ = g_eigen_heap.load(std::memory_order_relaxed);
    new0_ = sightline_heap::g_news.load(std::memory_order_relaxed);
    malloc0_ = sightline_heap::g_mallocs.load(std::memory_order_relaxed);
    Eigen::internal::set_is_malloc_allowed(false);
    sightline_heap::g_counting.store(true, std::memory_order_relaxed);
  }
  /// Stops counting; returns the allocations seen since start().
  long stop() {
    sightline_heap::g_counting.store(false, std::memory_order_relaxed);
    Eigen::internal::set_is_malloc_allowed(true);
    return (g_eigen_heap.load(std::memory_order_relaxed) - eigen0_) +
           (sightline_heap::g_news.load(std::memory_order_relaxed) - new0_) +
           (sightline_heap::g_mallocs.load(std::memory_order_relaxed) - malloc0_);
  }

 private:
  long eigen0_ = 0, new0_ = 0, malloc0_ = 0;
};

/// The guard works: an Eigen and an operator new allocation are both seen (run once per binary).
inline void check_allocation_counter() {
  AllocationCounter c;
  c.start();
  Eigen::VectorXd v(64);
  auto* p = new std::vector<int>(8);
  const long seen = c.stop();
  benchmark::DoNotOptimize(v.data());
  benchmark::DoNotOptimize(p->data());
  delete p;
  if (seen < 2) throw std::runtime_error(fmt::format("allocation counter is broken: saw {} of >= 2", seen));
}

// ------------------------------------------------------------------ statistics of samples
/// Quantile q in [0, 1] of the samples (nearest rank); sorts a copy.
inline double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - (q > 0.0 ? 1 : 0);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}
inline double median(const std::vector<double>& v) { return quantile(v, 0.5); }
inline double mean(const std::vector<double>& v) {
  double s = 0.0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / static_cast<double>(v.size());
}

/// Samples of one benchmark run, pre-reserved so that recording never allocates in the loop.
struct Samples {
  explicit Samples(benchmark::State& st) { v.reserve(static_cast<std::size_t>(st.max_iterations)); }
  void add(double x) {
    if (v.size() < v.capacity()) v.push_back(x);
  }
  std::vector<double> v;
};

/// median_us, p99_us, max_us of per-iteration samples [us].
inline void report_latency(benchmark::State& st, const std::vector<double>& us, const std::string& prefix = "") {
  st.counters[prefix + "median_us"] = median(us);
  st.counters[prefix + "p99_us"] = quantile(us, 0.99);
  st.counters[prefix + "max_us"] = us.empty() ? 0.0 : *std::max_element(us.begin(), us.end());
}

// ------------------------------------------------------------------ the scenario
/// The quick start's scene first (two poles, a box on the straight path), then more of the
/// reference scene (its two horizontal bars) and four boxes and a pole around the path.
inline std::vector<Obstacle> scene_obstacles() {
  std::vector<Obstacle> out;
  const std::pair<Vector3, Vector3> boxes[kMaxObstacles] = {
      {Vector3(1.0, 0.45, 2.0), Vector3(0.15, 0.15, 4.0)},  // pole (quick start)
      {Vector3(2.0, -0.45, 2.0), Vector3(0.15, 0.15, 4.0)}, // pole (quick start)
      {Vector3(3.0, 0.3, 1.6), Vector3(0.2, 0.2, 0.2)},     // box on the path (quick start)
      {Vector3(1.5, 0.0, 2.6), Vector3(0.15, 3.0, 0.15)},   // horizontal bar (reference scene)
      {Vector3(1.5, 0.0, 3.7), Vector3(0.15, 3.0, 0.15)},   // horizontal bar (reference scene)
      {Vector3(2.5, 1.1, 1.2), Vector3(0.3, 0.3, 0.3)},
      {Vector3(3.6, -0.7, 2.4), Vector3(0.3, 0.3, 0.3)},
      {Vector3(4.6, 1.3, 2.0), Vector3(0.15, 0.15, 4.0)},
  };
  for (const auto& [p, size] : boxes) {
    Obstacle o;
    o.position = p;
    o.size = size;
    out.push_back(o);
  }
  return out;
}

inline const Vector3 kTarget(10.0, 0.0, 1.0);

/// The quick start's goal: facing the target, where the pitched-down camera centres it.
inline M::State goal_state() {
  Vector3 goal(4.0, 0.5, 0.0);
  goal.z() = kTarget.z() + (kTarget - goal).head<2>().norm() * std::tan(0.21);
  return hover_state(goal, std::atan2(kTarget.y() - goal.y(), kTarget.x() - goal.x()));
}
inline M::State start_state() { return hover_state(Vector3(0.0, 0.0, 1.0)); }

/// The paper's problem (make_paper_ocp) with horizon N at dt = 0.2 s, the quick start's target
/// and goal, and the first `obstacles` obstacles of scene_obstacles().
inline PaperOcp make_problem(int N, int obstacles) {
  PaperProblemSettings ps;
  ps.ocp.horizon = N;
  PaperOcp ocp = make_paper_ocp(ps);
  ocp.set_target(kTarget);
  ocp.term<NavigationCost>().set_reference(goal_state());
  const auto all = scene_obstacles();
  for (int i = 0; i < obstacles; ++i) ocp.add_obstacle(all[static_cast<std::size_t>(i)]);
  return ocp;
}

inline RtiSettings rti_settings(QpFactorization factorization = QpFactorization::riccati,
                                QpMethod method = QpMethod::automatic) {
  RtiSettings rs;
  rs.control_period = 0.01;  // 100 Hz, one RTI per step, as in the quick start
  rs.qp_factorization = factorization;
  rs.qp_method = method;
  return rs;
}

inline constexpr double kControlPeriod = 0.01;
inline constexpr int kFlightSteps = 600;  // the quick start's 6 s

/// A closed-loop flight of the model itself (the plant is the NMPC's model, as in the quick
/// start), recorded once: the measured state at every step and what the solver did with it.
struct Flight {
  PaperOcp ocp;
  std::vector<M::State> states;
  std::vector<M::Input> commands;
  std::vector<int> qp_iterations;
  std::vector<Eigen::VectorXi> active_sets;  ///< the QP's active set after each feedback
  int non_solved = 0;
  double miss = 0.0;  ///< final distance to the goal [m]
  QpFactorization factorization = QpFactorization::riccati;  ///< of the solver that flew it
  QpMethod method = QpMethod::automatic;                     ///< ... and its QP path

  /// A new solver as the flight started it: reset at the start and prepared, so that every
  /// step is one feedback + one prepare. (RtiSolver is not copyable; this allocates.)
  void prime(std::optional<Solver>& s) const {
    s.emplace(ocp, rti_settings(factorization, method));
    s->reset(start_state());
    s->prepare();
  }
};

inline Flight record_flight(int N, int obstacles, int steps = kFlightSteps,
                            QpFactorization factorization = QpFactorization::riccati,
                            QpMethod method = QpMethod::automatic) {
  Flight f{make_problem(N, obstacles), {}, {}, {}, {}, 0, 0.0, factorization, method};
  std::optional<Solver> s;
  f.prime(s);
  M::State x = start_state();
  const M model;
  const Rk4<M> plant;
  for (int i = 0; i < steps; ++i) {
    f.states.push_back(x);
    const auto& sum = s->feedback(x);
    f.commands.push_back(sum.command);
    f.qp_iterations.push_back(sum.qp_iterations);
    f.non_solved += sum.status != SolverStatus::solved;
    f.active_sets.push_back(s->qp_results().active_set);
    const M::Input u = sum.command;
    s->prepare();
    plant.integrate(model, x, u, kControlPeriod, x);
  }
  f.miss = (x.head<3>() - goal_state().head<3>()).norm();
  return f;
}

/// Flights are recorded once per (N, obstacles, factorisation, QP path) and kept for the
/// process (the replay checks every command bitwise, so each solver flies its own).
inline const Flight& flight(int N, int obstacles, QpFactorization factorization = QpFactorization::riccati,
                            QpMethod method = QpMethod::automatic) {
  static std::map<std::tuple<int, int, QpFactorization, QpMethod>, Flight> cache;
  const std::tuple key{N, obstacles, factorization, method};
  auto it = cache.find(key);
  if (it == cache.end())
    it = cache.emplace(key, record_flight(N, obstacles, kFlightSteps, factorization, method)).first;
  return it->second;
}

inline void report_flight(benchmark::State& st, const Flight& f) {
  st.counters["flight_non_solved"] = f.non_solved;
  st.counters["flight_miss_m"] = f.miss;
}

}  // namespace sightline_bench
