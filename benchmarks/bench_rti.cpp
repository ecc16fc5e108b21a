// The real-time iteration as the control loop runs it: RTI step (feedback + prepare) and
// feedback alone along a pre-recorded closed-loop flight, for 0..8 obstacles and N = 10..80;
// both QP paths side by side for N = 10..160 (RtiStepByPath, SqpByPath); full convergence
// against Ipopt; closed-loop throughput. docs/performance.md has the results.
#include "bench_common.hpp"  // first: allocation counting must see Eigen before anything else

namespace {

using namespace sightline_bench;

// ------------------------------------------------------------------ RTI along a flight
/// Replays the recorded flight: each iteration is one control step, feedback(x_i) then
/// prepare(), timed with steady_clock. After the last state a new solver is primed
/// (untimed), so every step is one the real flight took. Manual time is the step
/// (kStep) or the feedback call alone (kFeedback); the other phases are counters.
enum class Timed { step, feedback };

/// The replay's own checks: the flight's figures, and an error unless every replayed command
/// was the recorded one and the recorded flight solved every step and reached the goal.
void finish_replay(benchmark::State& st, const Flight& f, long mismatches) {
  st.counters["replay_mismatch"] = static_cast<double>(mismatches);
  report_flight(st, f);
  if (mismatches > 0) st.SkipWithError("the replay left the recorded flight: the timings are not of that flight");
  if (f.non_solved > 0 || f.miss > 0.5) st.SkipWithError("the recorded flight did not solve every step or missed the goal");
}

template <Timed kTimed, QpFactorization kFactorization = QpFactorization::riccati,
          QpMethod kMethod = QpMethod::automatic>
void BM_Rti(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  const int obstacles = static_cast<int>(st.range(1));
  // RtiStepByPath: the third argument chooses the QP path (0 condensed, 1 stage-wise).
  const QpMethod method =
      st.range(2) < 0 ? kMethod : (st.range(2) == 0 ? QpMethod::condensed : QpMethod::stagewise);
  const Flight& f = flight(N, obstacles, kFactorization, method);
  std::optional<Solver> solver;
  f.prime(solver);
  Samples step(st), fb(st), prep(st), lin(st), cond(st), qp(st), expand(st);
  AllocationCounter counter;
  long allocations = 0, mismatches = 0, qp_iterations = 0, steps = 0;
  std::size_t i = 0;
  const CpuShare share;
  for (auto _ : st) {
    if (i == f.states.size()) {
      f.prime(solver);  // untimed, uncounted: back to the start of the flight
      i = 0;
    }
    counter.start();
    const auto t0 = Clock::now();
    const auto& s = solver->feedback(f.states[i]);
    const auto t1 = Clock::now();
    // s is the solver's summary, which prepare() updates: keep what is needed (untimed).
    const double qp_us = s.timing.qp_us;
    const int qp_iters = s.qp_iterations;
    const bool same = s.command == f.commands[i];
    const auto t2 = Clock::now();
    solver->prepare();
    const auto t3 = Clock::now();
    allocations += counter.stop();
    const double fb_us = us_between(t0, t1), prep_us = us_between(t2, t3), step_us = fb_us + prep_us;
    st.SetIterationTime(1e-6 * (kTimed == Timed::step ? step_us : fb_us));
    step.add(step_us);
    fb.add(fb_us);
    prep.add(prep_us);
    const SolverTimings& tp = solver->summary().timing;  // of this prepare()
    lin.add(tp.linearize_us);
    cond.add(tp.condense_us);
    expand.add(tp.expand_us);
    qp.add(qp_us);
    qp_iterations += qp_iters;
    mismatches += !same;
    ++steps;
    ++i;
  }
  share.report(st);
  report_latency(st, kTimed == Timed::step ? step.v : fb.v);
  if (kTimed == Timed::step) st.counters["feedback_median_us"] = median(fb.v);
  st.counters["prepare_median_us"] = median(prep.v);
  st.counters["linearize_us"] = median(lin.v);
  st.counters["condense_us"] = median(cond.v);  // condense + the QP's preparation
  st.counters["qp_us"] = median(qp.v);
  std::vector<double> qp_alone(cond.v.size());  // the QP from stage data to solution, per step
  for (std::size_t j = 0; j < qp_alone.size(); ++j) qp_alone[j] = cond.v[j] + qp.v[j];
  st.counters["qp_alone_us"] = median(qp_alone);
  st.counters["expand_us"] = median(expand.v);
  st.counters["allocs_per_step"] = static_cast<double>(allocations) / static_cast<double>(std::max(1L, steps));
  st.counters["qp_iters_mean"] = static_cast<double>(qp_iterations) / static_cast<double>(std::max(1L, steps));
  finish_replay(st, f, mismatches);
}

/// The same replay with the caches evicted before every kColdStride-th step, and only those
/// steps timed: what a control step costs when other work ran on the core since the last one
/// (its code and data no longer cached). One pass of the flight (100 timed steps of 600).
constexpr int kColdStride = 6;

void BM_RtiCold(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  const int obstacles = static_cast<int>(st.range(1));
  const Flight& f = flight(N, obstacles, QpFactorization::riccati);
  std::optional<Solver> solver;
  f.prime(solver);
  const CacheEvictor evict;
  Samples step(st), fb(st);
  long mismatches = 0;
  std::size_t i = 0;
  const CpuShare share;
  for (auto _ : st) {
    for (int k = 0; k < kColdStride; ++k, ++i) {
      if (i == f.states.size()) {
        f.prime(solver);
        i = 0;
      }
      const bool timed = k == kColdStride - 1;
      if (timed) evict();
      const auto t0 = Clock::now();
      const bool same = solver->feedback(f.states[i]).command == f.commands[i];
      const auto t1 = Clock::now();
      solver->prepare();
      const auto t2 = Clock::now();
      mismatches += !same;
      if (timed) {
        st.SetIterationTime(1e-6 * us_between(t0, t2));
        step.add(us_between(t0, t2));
        fb.add(us_between(t0, t1));
      }
    }
  }
  share.report(st);
  report_latency(st, step.v);
  st.counters["feedback_median_us"] = median(fb.v);
  finish_replay(st, f, mismatches);
}

/// Every run replays whole flights (600 steps each), so the statistics cover the whole
/// flight, not its first steps: passes per horizon keep a run between 0.5 and 5 s.
int passes(int N) { return N <= 10 ? 10 : N <= 20 ? 4 : N <= 40 ? 2 : 1; }

void register_rti() {
  for (const bool feedback_only : {false, true}) {
    for (int N : {10, 20, 40, 80}) {
      auto* b = benchmark::RegisterBenchmark(feedback_only ? "RtiFeedback" : "RtiStep",
                                             feedback_only ? BM_Rti<Timed::feedback> : BM_Rti<Timed::step>);
      b->ArgNames({"N", "obstacles", "path"});
      if (N == 10) {
        for (int o = 0; o <= kMaxObstacles; ++o)
          if (!feedback_only || o == 0 || o == 1 || o == 3 || o == 8) b->Args({N, o, -1});
      } else {
        b->Args({N, 3, -1});
      }
      b->Iterations(passes(N) * kFlightSteps)->UseManualTime()->Unit(benchmark::kMicrosecond);
    }
  }
  // The same steps with the condensed H formed and factorised densely (RtiSettings::
  // qp_factorization = dense, the only path before the Riccati factorisation), to compare.
  for (int N : {10, 80}) {
    auto* b = benchmark::RegisterBenchmark("RtiStepDenseCholesky",
                                           BM_Rti<Timed::step, QpFactorization::dense, QpMethod::condensed>);
    b->ArgNames({"N", "obstacles", "path"})->Args({N, 3, -1});
    b->Iterations(passes(N) * kFlightSteps)->UseManualTime()->Unit(benchmark::kMicrosecond);
  }
  // Both QP paths side by side, 3 obstacles: path 0 condensed (DenseQp), 1 stage-wise
  // (StagewiseQp). Each flies its own flight (the replay is bitwise).
  for (int N : {10, 20, 40, 80, 160}) {
    for (int path : {0, 1}) {
      auto* b = benchmark::RegisterBenchmark("RtiStepByPath", BM_Rti<Timed::step>);
      b->ArgNames({"N", "obstacles", "path"})->Args({N, 3, path});
      b->Iterations(std::max(1, passes(N)) * kFlightSteps)->UseManualTime()->Unit(benchmark::kMicrosecond);
    }
  }
  benchmark::RegisterBenchmark("RtiStepCold", BM_RtiCold)
      ->ArgNames({"N", "obstacles"})
      ->Args({10, 3})
      ->Iterations(kFlightSteps / kColdStride)
      ->UseManualTime()
      ->Unit(benchmark::kMicrosecond);
}

// ------------------------------------------------------------------ closed-loop throughput
/// The quick start's 6 s flight from hover, solver and plant together, one flight per
/// iteration (a new primed solver each time, untimed). plant 0: the NMPC's model
/// (RK4, as the quick start); plant 1: the rigid-body hexarotor (1 ms RK4 substeps) behind
/// the attitude controller at 1 kHz.
void BM_ClosedLoop(benchmark::State& st) {
  const bool rigid = st.range(0) != 0;
  const Flight& f = flight(10, 3);
  std::optional<Solver> solver;
  const M model;
  const Rk4<M> rk4;
  const AttitudeController controller;
  MultirotorPlant plant;
  Samples wall(st);
  double miss = 0.0;
  int non_solved = 0;
  const CpuShare share;
  for (auto _ : st) {
    f.prime(solver);  // untimed
    plant.reset(plant.hover_state(start_state().head<3>()));
    M::State x = start_state();
    non_solved = 0;
    const auto t0 = Clock::now();
    for (int i = 0; i < kFlightSteps; ++i) {
      const auto& s = solver->feedback(x);
      const M::Input u = s.command;
      non_solved += s.status != SolverStatus::solved;
      solver->prepare();
      if (!rigid) {
        rk4.integrate(model, x, u, kControlPeriod, x);
      } else {
        for (int j = 0; j < 10; ++j) {  // 1 kHz attitude loop inside the 100 Hz NMPC step
          const auto out = controller.compute(u, plant.attitude(), plant.body_rates());
          plant.step(out.rotor_speed_commands, 1e-3);
        }
        x << plant.position(), plant.velocity(), plant.euler_zyx();
      }
    }
    const double us = us_between(t0, Clock::now());
    st.SetIterationTime(1e-6 * us);
    wall.add(us);
    miss = (x.head<3>() - goal_state().head<3>()).norm();
  }
  share.report(st);
  const double flight_s = kFlightSteps * kControlPeriod;
  st.counters["sim_s_per_wall_s"] = flight_s / (1e-6 * median(wall.v));
  st.counters["step_us"] = median(wall.v) / kFlightSteps;
  st.counters["flight_miss_m"] = miss;
  st.counters["flight_non_solved"] = non_solved;
}
BENCHMARK(BM_ClosedLoop)->Name("ClosedLoop")->ArgName("rigid_body")->Arg(0)->Arg(1)->UseManualTime()->Unit(benchmark::kMillisecond);

// ------------------------------------------------------------------ full convergence vs Ipopt
/// RtiSolver::solve to its tolerance (1e-6) from hover at the start, and (with Ipopt) Ipopt on
/// OcpNlp of the same problem from the same hover start, to the same tolerance, in one run.
/// Each iteration times each solver twice:
/// - warm: right after an untimed run of its own on the same problem (its code and tables in
///   the caches, as in any repeated benchmark). Manual time and ipopt_over_sqp are these.
/// - cold: right after the caches are evicted (CacheEvictor): ipopt_over_sqp_cold.
/// Both solvers see the same cache state in each pair. (Until round 12 the two alternated, so
/// each SQP solve followed an Ipopt solve, which evicts the SQP's code from every cache level,
/// while each Ipopt solve followed a 0.1-0.4 ms SQP solve that leaves most of Ipopt's working
/// set cached: a cold SQP against a warm Ipopt. docs/performance.md, round 13.)
/// The SQP's timed runs start from a new solver (constructed untimed); Ipopt's include OcpNlp's
/// construction.
void BM_FullSolve(benchmark::State& st) {
  const int obstacles = static_cast<int>(st.range(0));
  // Both solvers with the same Hessian: the Lagrangian's (exact) or Gauss-Newton's.
  const HessianModel hessian = st.range(1) ? HessianModel::exact : HessianModel::gauss_newton;
  const PaperOcp ocp = make_problem(10, obstacles);
  RtiSettings rs = rti_settings();
  rs.tolerance = 1e-6;
  rs.solve_hessian = hessian;
  std::optional<SqpSolver<PaperOcp>> sqp;
  const M::State x0 = start_state();
  Samples sqp_us(st), sqp_cold_us(st);
  int sqp_iterations = 0, sqp_gauss_newton_fallbacks = 0;
  double sqp_objective = 0.0;
  bool sqp_solved = true;
  const auto run_sqp = [&] {
    sqp.emplace(ocp, rs);  // untimed: a new solver, so the solve starts from hover at x0
    const auto t0 = Clock::now();
    const auto& s = sqp->solve(x0);
    const double us = us_between(t0, Clock::now());
    sqp_iterations = s.sqp_iterations;
    sqp_gauss_newton_fallbacks = s.gauss_newton_fallbacks;
    sqp_objective = s.objective;
    sqp_solved = sqp_solved && s.status == SolverStatus::solved;
    return us;
  };
#if SIGHTLINE_HAS_IPOPT
  IpoptSettings is;
  is.tolerance = 1e-6;
  IpoptSolver ipopt(is);
  Samples ipopt_us(st), ipopt_cold_us(st), ipopt_inside_us(st);
  int ipopt_iterations = 0;
  double ipopt_objective = 0.0;
  bool ipopt_solved = true;
  const auto run_ipopt = [&] {
    const auto t0 = Clock::now();
    OcpNlp<PaperOcp> nlp(ocp, x0);
    nlp.set_hessian(hessian);
    const IpoptResult r = ipopt.solve(nlp);
    const double us = us_between(t0, Clock::now());
    ipopt_iterations = r.iterations;
    ipopt_objective = r.objective;
    ipopt_solved = ipopt_solved && r.converged();
    return std::pair{us, r.solve_time_us};
  };
#endif
  const CacheEvictor evict;
  const CpuShare share;
  for (auto _ : st) {
    run_sqp();
    const double us = run_sqp();
    st.SetIterationTime(1e-6 * us);
    sqp_us.add(us);
#if SIGHTLINE_HAS_IPOPT
    run_ipopt();
    const auto [ipopt_wall, ipopt_inside] = run_ipopt();
    ipopt_us.add(ipopt_wall);
    ipopt_inside_us.add(ipopt_inside);
#endif
    evict();
    sqp_cold_us.add(run_sqp());
#if SIGHTLINE_HAS_IPOPT
    evict();
    ipopt_cold_us.add(run_ipopt().first);
#endif
  }
  share.report(st);
  st.counters["sqp_median_us"] = median(sqp_us.v);
  st.counters["sqp_cold_median_us"] = median(sqp_cold_us.v);
  st.counters["sqp_iterations"] = sqp_iterations;
  st.counters["sqp_gauss_newton_fallbacks"] = sqp_gauss_newton_fallbacks;
  st.counters["sqp_solved"] = sqp_solved;
  st.counters["sqp_objective"] = sqp_objective;
#if SIGHTLINE_HAS_IPOPT
  st.counters["ipopt_median_us"] = median(ipopt_us.v);
  st.counters["ipopt_cold_median_us"] = median(ipopt_cold_us.v);
  st.counters["ipopt_solve_time_us"] = median(ipopt_inside_us.v);  // IpoptResult's own figure
  st.counters["ipopt_iterations"] = ipopt_iterations;
  st.counters["ipopt_solved"] = ipopt_solved;
  st.counters["ipopt_objective"] = ipopt_objective;
  st.counters["ipopt_over_sqp"] = median(ipopt_us.v) / median(sqp_us.v);
  st.counters["ipopt_over_sqp_cold"] = median(ipopt_cold_us.v) / median(sqp_cold_us.v);
  // The ratio compares two solutions of one NLP only if both converged to the same one.
  if (!sqp_solved || !ipopt_solved)
    st.SkipWithError("a solve did not converge: the ratio is not of two solutions");
  else if (std::abs(sqp_objective - ipopt_objective) > 1e-6 * std::max(1.0, std::abs(ipopt_objective)))
    st.SkipWithError("the SQP and Ipopt reached different objectives: the ratio compares different solutions");
#else
  if (!sqp_solved) st.SkipWithError("a solve did not converge");
#endif
}
BENCHMARK(BM_FullSolve)
    ->Name("FullSolve")
    ->ArgNames({"obstacles", "exact_hessian"})
    ->ArgsProduct({{0, 3}, {0, 1}})
    ->Iterations(7)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

/// SqpSolver::solve to convergence (exact Hessian, 1e-6, 3 obstacles) from hover at the start
/// on both QP paths side by side for N = 10..160: path 0 condensed, 1 stage-wise. As in
/// FullSolve, warm is right after an untimed run of its own (manual time), cold right after
/// the caches are evicted; each from a new solver.
void BM_SqpByPath(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  const PaperOcp ocp = make_problem(N, 3);
  RtiSettings rs = rti_settings(QpFactorization::riccati, st.range(1) ? QpMethod::stagewise : QpMethod::condensed);
  rs.tolerance = 1e-6;
  rs.solve_hessian = HessianModel::exact;
  std::optional<SqpSolver<PaperOcp>> sqp;
  const M::State x0 = start_state();
  Samples warm(st), cold(st);
  int iterations = 0, qp_iterations = 0;
  bool solved = true;
  double objective = 0.0;
  const auto run = [&] {
    sqp.emplace(ocp, rs);
    const auto t0 = Clock::now();
    const auto& s = sqp->solve(x0);
    const double us = us_between(t0, Clock::now());
    iterations = s.sqp_iterations;
    qp_iterations = s.qp_iterations;
    objective = s.objective;
    solved = solved && s.status == SolverStatus::solved;
    return us;
  };
  const CacheEvictor evict;
  const CpuShare share;
  for (auto _ : st) {
    run();
    const double us = run();
    st.SetIterationTime(1e-6 * us);
    warm.add(us);
    evict();
    cold.add(run());
  }
  share.report(st);
  st.counters["sqp_median_us"] = median(warm.v);
  st.counters["sqp_cold_median_us"] = median(cold.v);
  st.counters["sqp_iterations"] = iterations;
  st.counters["qp_iterations"] = qp_iterations;
  st.counters["objective"] = objective;
  if (!solved) st.SkipWithError("a solve did not converge");
}
BENCHMARK(BM_SqpByPath)
    ->Name("SqpByPath")
    ->ArgNames({"N", "path"})
    ->ArgsProduct({{10, 20, 40, 80, 160}, {0, 1}})
    ->Iterations(7)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

/// SqpSolver::solve to convergence (exact Hessian, 1e-6, 3 obstacles) at every control step
/// of the recorded flight, each warm-started from the previous step's solution: the converged
/// solve as a receding-horizon loop runs it (NmpcController with iterations_per_step > 1), on
/// both QP paths (path 0 condensed, 1 stage-wise). SqpByPath is the other end: from hover,
/// with the whole goal jump to converge. The flight's first step is that solve from hover, so
/// it is solved untimed by a new solver, each time the replay starts again.
void BM_SqpAlongFlight(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  const Flight& f = flight(N, 3, QpFactorization::riccati);
  RtiSettings rs = rti_settings(QpFactorization::riccati, st.range(1) ? QpMethod::stagewise : QpMethod::condensed);
  rs.tolerance = 1e-6;
  rs.solve_hessian = HessianModel::exact;
  rs.max_iterations = 50;
  std::optional<SqpSolver<PaperOcp>> sqp;
  const auto restart = [&] {
    sqp.emplace(f.ocp, rs);
    sqp->reset(start_state());
    sqp->solve(f.states[0]);
  };
  restart();
  Samples us(st), iterations(st);
  AllocationCounter counter;
  long allocations = 0, steps = 0, not_solved = 0;
  std::size_t i = 1;
  const CpuShare share;
  for (auto _ : st) {
    if (i == f.states.size()) {
      restart();
      i = 1;
    }
    counter.start();
    const auto t0 = Clock::now();
    const auto& s = sqp->solve(f.states[i]);
    const double t = us_between(t0, Clock::now());
    allocations += counter.stop();
    st.SetIterationTime(1e-6 * t);
    us.add(t);
    iterations.add(s.sqp_iterations);
    not_solved += s.status != SolverStatus::solved;
    ++steps;
    ++i;
  }
  share.report(st);
  report_latency(st, us.v);
  st.counters["sqp_iterations_median"] = median(iterations.v);
  st.counters["sqp_iterations_max"] = iterations.v.empty() ? 0.0 : *std::max_element(iterations.v.begin(), iterations.v.end());
  st.counters["allocs_per_step"] = static_cast<double>(allocations) / static_cast<double>(std::max(1L, steps));
  st.counters["not_solved"] = static_cast<double>(not_solved);
  if (not_solved > 0) st.SkipWithError("a step's solve did not converge");
}
BENCHMARK(BM_SqpAlongFlight)
    ->Name("SqpAlongFlight")
    ->ArgNames({"N", "path"})
    ->ArgsProduct({{10, 20, 40, 80, 160}, {0, 1}})
    ->Iterations(599)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

/// What one steady_clock reading costs here (every timed sample pays two).
void BM_ClockNow(benchmark::State& st) {
  for (auto _ : st) benchmark::DoNotOptimize(Clock::now());
}
BENCHMARK(BM_ClockNow)->Name("SteadyClockNow");

}  // namespace

int main(int argc, char** argv) {
  sightline_bench::check_allocation_counter();
  register_rti();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
