#!/usr/bin/env python3
"""A weight sweep over a campaign: one row per value of a scenario field, the same flights
(seeds) in every row, then a table and a plot of the failure rate against the value.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/tune.py \\
        --field controller.obstacle_penalty.l1 --weights 0 1000 1e6 --flights 20

By default the paper's scene with the moving cube appearing 0.6 s after each new goal (Table I's
hard rows). Writes <out>/sweep.md and <out>/failure_rate.png (docs/python.md).
"""

import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402

import sightline  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-s", "--scenario", help="YAML scenario (default: the paper's scene)")
    ap.add_argument("--field", default="controller.obstacle_penalty.l1", help="dotted field to sweep")
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 1e3, 1e6], help="values of the field")
    ap.add_argument("-n", "--flights", type=int, default=20, help="flights per value")
    ap.add_argument("-j", "--threads", type=int, default=0, help="worker threads (0: all cores)")
    ap.add_argument("--dynamic-delay", type=float, default=0.6,
                    help="the moving cube's delay [s]; negative: no moving cube")
    ap.add_argument("-o", "--out", default="tune", help="output folder")
    a = ap.parse_args(argv)

    base = sightline.load_scenario(a.scenario) if a.scenario else sightline.default_scenario()
    if a.dynamic_delay >= 0:
        base.dynamic_obstacle.enabled = True
        base.dynamic_obstacle.delay = a.dynamic_delay
    sightline.get_field(base, a.field)  # a misspelt field fails here, not after the flights
    rows = []
    for w in a.weights:
        s = base.copy()
        sightline.set_field(s, a.field, w)
        rows.append((f"{a.field} = {w:g}", s))

    run = sightline.campaign(rows, flights=a.flights, threads=a.threads)
    sums = run.summaries()

    lines = [f"Sweep of {a.field}, {a.flights} flights each (same seeds in every row)", "",
             f"| {a.field} | flights | failures | failure rate [%] | avg pixel error [px] | min clearance [m] |",
             "|---|---|---|---|---|---|"]
    for w, m in zip(a.weights, sums):
        lines.append(f"| {w:g} | {m.flights} | {m.failures} | {m.failure_rate_pct:.1f} | "
                     f"{m.avg_pixel_error:.0f} | {m.min_clearance:.3f} |")
    table = "\n".join(lines) + "\n"
    print(table)

    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.md").write_text(table)
    (out / "flights.csv").write_text(run.flights_csv())

    fig, ax = plt.subplots(figsize=(5, 3.2))
    positions = list(range(len(a.weights)))  # evenly spaced: the values may span decades
    ax.plot(positions, [m.failure_rate_pct for m in sums], "o-")
    ax.set_xticks(positions, [f"{w:g}" for w in a.weights])
    ax.set_xlabel(a.field)
    ax.set_ylabel("failure rate [%]")
    ax.set_ylim(bottom=0)
    cube = f", moving cube {a.dynamic_delay:g} s after each goal" if a.dynamic_delay >= 0 else ""
    ax.set_title(f"scene '{base.name}'{cube}: {a.flights} flights per value", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = out / "failure_rate.png"
    fig.savefig(png, dpi=120)
    print(f"wrote {out / 'sweep.md'}, {out / 'flights.csv'}, {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
