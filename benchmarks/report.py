#!/usr/bin/env python3
"""Markdown tables from one run of the benchmark binaries (their --benchmark_out JSON files).

    python3 benchmarks/report.py rti.json parts.json

Every number printed is read from the files; nothing is computed here except sums of phases.
"""
import json
import re
import sys


def load(paths):
    rows = {}
    context = None
    for path in paths:
        with open(path) as f:
            data = json.load(f)
        context = context or data.get("context", {})
        # With --benchmark_repetitions, the median of the repetitions stands for the benchmark.
        has_aggregates = any(b.get("run_type") == "aggregate" for b in data["benchmarks"])
        for b in data["benchmarks"]:
            if has_aggregates and b.get("aggregate_name") != "median":
                continue
            # Drop the /iterations:N, /manual_time and _median suffixes: names as in the docs.
            name = re.sub(r"/(iterations:\d+|manual_time|repeats:\d+)|_median$", "", b.get("run_name", b["name"]))
            rows[name] = b
    return rows, context


def fmt(v, digits=1):
    if v is None:
        return "–"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.{digits}f}"


def time_us(b, key="real_time"):
    scale = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}[b["time_unit"]]
    return b[key] * scale


def rti_table(rows):
    print("| N | obstacles | RTI step median | p99 | feedback median | p99 | prepare median | "
          "linearize | condense + set_matrices | QP (feedback) | expand | QP iterations / step | "
          "allocations / step | cpu share |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, b in rows.items():
        m = re.fullmatch(r"RtiStep/N:(\d+)/obstacles:(\d+)", name)
        if not m:
            continue
        fb = rows.get(name.replace("RtiStep", "RtiFeedback"), {})
        print(f"| {m[1]} | {m[2]} | {fmt(b['median_us'])} | {fmt(b['p99_us'])} | "
              f"{fmt(fb.get('median_us', b['feedback_median_us']))} | {fmt(fb.get('p99_us'))} | "
              f"{fmt(b['prepare_median_us'])} | {fmt(b['linearize_us'])} | {fmt(b['condense_us'])} | "
              f"{fmt(b['qp_us'])} | {fmt(b['expand_us'], 2)} | {b['qp_iters_mean']:.3f} | "
              f"{b['allocs_per_step']:g} | {b.get('cpu_share', float('nan')):.3f} |")
    print()


def parts_table(rows):
    # CPU time: on a shared machine it leaves out the time the thread was descheduled.
    print("| benchmark | CPU time [us] | allocations | notes |")
    print("|---|---|---|---|")
    skip = ("RtiStep", "RtiFeedback", "ClosedLoop", "FullSolve", "SteadyClockNow")
    for name, b in rows.items():
        if name.startswith(skip):
            continue
        notes = []
        for key in ("s_per_call", "qp_iterations", "active_set_changes", "working_set", "m", "n", "m_used"):
            if key in b:
                v = b[key]
                notes.append(f"{key}={v * 1e9:.0f} ns" if key == "s_per_call" else f"{key}={v:g}")
        allocs = b.get("allocs_per_iter")
        t = time_us(b, "cpu_time")
        print(f"| {name} | {fmt(t, 3 if t < 1 else 2)} | "
              f"{'–' if allocs is None else f'{allocs:g}'} | {', '.join(notes)} |")
    print()


def other_tables(rows):
    # warm: each solver right after a run of its own; cold: after the caches were evicted.
    print("| full convergence | SQP median [ms] warm / cold | SQP iterations | "
          "Ipopt median [ms] warm / cold | Ipopt iterations | Ipopt / SQP warm / cold | objectives (SQP, Ipopt) |")
    print("|---|---|---|---|---|---|---|")
    nan = float("nan")
    for name, b in rows.items():
        if name.startswith("FullSolve/"):
            print(f"| {name} | {b['sqp_median_us'] / 1e3:.3f} / {b.get('sqp_cold_median_us', nan) / 1e3:.3f} | "
                  f"{b['sqp_iterations']:g} | {b.get('ipopt_median_us', nan) / 1e3:.2f} / "
                  f"{b.get('ipopt_cold_median_us', nan) / 1e3:.2f} | {b.get('ipopt_iterations', 0):g} | "
                  f"{b.get('ipopt_over_sqp', nan):.1f} / {b.get('ipopt_over_sqp_cold', nan):.1f} | "
                  f"{b['sqp_objective']:.4f}, {b.get('ipopt_objective', nan):.4f} |")
    print()
    for name, b in rows.items():
        if name.startswith("RtiStepCold/"):
            print(f"{name}, caches evicted before each timed step: RTI step median {fmt(b['median_us'])} us, "
                  f"p99 {fmt(b['p99_us'])} us, feedback median {fmt(b['feedback_median_us'])} us\n")
    print("| closed loop (6 s flight) | wall per flight [ms] | per step [us] | simulated s per wall s | miss [m] |")
    print("|---|---|---|---|---|")
    for name, b in rows.items():
        if name.startswith("ClosedLoop/"):
            print(f"| {name} | {time_us(b) / 1e3:.1f} | {b['step_us']:.1f} | {b['sim_s_per_wall_s']:.0f} | "
                  f"{b['flight_miss_m']:.3f} |")
    if "SteadyClockNow" in rows:
        print(f"\nsteady_clock::now(): {time_us(rows['SteadyClockNow']) * 1e3:.1f} ns")
    print()


def main():
    rows, context = load(sys.argv[1:])
    print(f"host: {context.get('host_name')}, {context.get('num_cpus')} CPUs at {context.get('mhz_per_cpu')} MHz, "
          f"date {context.get('date')}\n")
    shares = [(b["cpu_share"], n) for n, b in rows.items() if "cpu_share" in b]
    if shares:
        low = min(shares)
        print(f"lowest cpu_share: {low[0]:.3f} ({low[1]}); below ~0.99 another process shared the core\n")
    rti_table(rows)
    other_tables(rows)
    parts_table(rows)


if __name__ == "__main__":
    main()
