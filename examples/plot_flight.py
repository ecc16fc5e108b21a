#!/usr/bin/python3
"""Plots of a Sightline flight or campaign (matplotlib, Agg backend: PNG files only).

  plot_flight.py FLIGHT_DIR            log.csv + scene.csv of sightline_fly ->
      trajectory.png    top and side views, boxes, goals, the moving obstacle's path (one line per
                        cube), the failure if any (from summary.txt) (paper Fig. 5e-f)
      pixel_error.png   pixel error coloured by target depth, nearest-obstacle distance and
                        distance to the goal (paper Fig. 3)
      compute_time.png  compute time per step and per phase (paper Fig. 6, one flight)
  plot_flight.py --campaign CAMPAIGN_DIR   timing.csv of sightline_campaign ->
      compute_time.png  compute time per phase for every row (paper Fig. 6)

Run it with /usr/bin/python3 (Debian's python3-matplotlib).
"""
import csv
import math
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter  # noqa: E402

PHASES = ("planning", "steady", "emergency")
PHASE_COLOURS = {"planning": "tab:blue", "steady": "tab:green", "emergency": "tab:red"}


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def column(rows, key):
    return [float(r[key]) for r in rows]


def time_axis(ax, values):
    """Compute times on a y axis labelled at the data's scale: linear when they span less than a
    factor of 20 (a log axis then shows no label at all between two powers of ten), else log
    with plain numbers at 1, 2 and 5 of each decade."""
    values = [v for v in values if v > 0]
    if not values:
        return
    lo, hi = min(values), max(values)
    if hi < 20 * lo:
        ax.set_ylim(0, 1.1 * hi)
        return
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())


def cube_path(log, scene, key):
    """The moving cube's coordinate `key` per step, NaN between one cube and the next, so that
    a plotted line does not join them: a cube is the next one from its spawn time on."""
    spawn_times = sorted(float(r["t"]) for r in scene if r["kind"] == "spawn")
    path, cube = [], -1
    for r in log:
        now = sum(float(r["t"]) >= t - 1e-9 for t in spawn_times) - 1
        if now != cube and cube >= 0:
            path.append(math.nan)
        cube = now
        path.append(float(r[key]))
    return path


def failure_of(flight_dir):
    """(reason, time [s]) from summary.txt, or None when the flight did not fail."""
    try:
        with open(os.path.join(flight_dir, "summary.txt")) as f:
            m = re.search(r"failure (\w+) at ([-0-9.]+) s", f.readline())
    except OSError:
        return None
    return (m.group(1), float(m.group(2))) if m else None


def draw_boxes(ax, scene, a, b):
    """Boxes projected on the plane of axes a, b (0 = x, 1 = y, 2 = z)."""
    keys = ("x", "y", "z")
    size = ("sx", "sy", "sz")
    for r in scene:
        if r["kind"] not in ("box", "spawn"):
            continue
        ca, cb = float(r[keys[a]]), float(r[keys[b]])
        sa, sb = float(r[size[a]]), float(r[size[b]])
        colour = "tab:red" if r["kind"] == "spawn" else "0.45"
        ax.add_patch(Rectangle((ca - sa / 2, cb - sb / 2), sa, sb, color=colour, alpha=0.6, zorder=1))


def plot_trajectory(log, scene, out, failure=None):
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
    views = ((axes[0], 0, 1, "top view", "y [m]"), (axes[1], 0, 2, "side view", "z [m]"))
    keys = ("px", "py", "pz")
    dyn = ("dyn_x", "dyn_y", "dyn_z")
    t = column(log, "t")
    for ax, a, b, title, ylabel in views:
        draw_boxes(ax, scene, a, b)
        sc = ax.scatter(column(log, keys[a]), column(log, keys[b]), c=t, s=3, cmap="viridis", zorder=3)
        da, db = cube_path(log, scene, dyn[a]), cube_path(log, scene, dyn[b])
        if any(not math.isnan(v) for v in da):
            ax.plot(da, db, color="tab:red", lw=1.5, ls="--", label="dynamic obstacle path", zorder=2)
        if failure:  # where the vehicle was at the failure (the last step before it)
            before = [r for r in log if float(r["t"]) <= failure[1] + 1e-9]
            at = before[-1] if before else log[-1]
            ax.plot(float(at[keys[a]]), float(at[keys[b]]), marker="X", ms=14, color="tab:red", mec="k", zorder=5,
                    ls="none", label=f"failure: {failure[0]} at {failure[1]:.2f} s")
        for r in scene:
            p = (float(r["x"]), float(r["y"]), float(r["z"]))
            if r["kind"] == "goal":
                ax.plot(p[a], p[b], marker="*", ms=14, color="gold", mec="k", zorder=4)
            elif r["kind"] == "target":
                ax.plot(p[a], p[b], marker="s", ms=9, color="k", zorder=4)
        ax.plot(float(log[0][keys[a]]), float(log[0][keys[b]]), marker="o", ms=8, color="tab:blue", mec="k", zorder=4)
        ax.set_xlabel("x [m]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        if failure or any(not math.isnan(v) for v in da):
            ax.legend(loc="best", fontsize=8)
    fig.suptitle("trajectory (start: circle, goals: stars, target: black square, red: moving obstacle"
                 + (", X: failure)" if failure else ")"))
    fig.colorbar(sc, ax=axes, label="t [s]", shrink=0.8)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def plot_pixel_error(log, out):
    t = column(log, "t")
    err = column(log, "pixel_error")
    nearest = [min(float(r["static_distance"]), float(r["dynamic_distance"])) for r in log]
    colourings = (
        ("target depth [m]", column(log, "target_depth"), "plasma"),
        ("nearest obstacle distance [m]", nearest, "viridis"),
        ("distance to the goal [m]", column(log, "goal_distance"), "cividis"),
    )
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for ax, (label, values, cmap) in zip(axes, colourings):
        sc = ax.scatter(t, err, c=values, s=4, cmap=cmap)
        fig.colorbar(sc, ax=ax, label=label)
        ax.set_ylabel("pixel error [px]")
        ax.grid(alpha=0.3)
    axes[0].set_title("target reprojection error |s| (paper Fig. 3)")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def plot_compute_time(log, out):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    for phase in PHASES:
        rows = [r for r in log if r["phase"] == phase]
        if rows:
            axes[0].scatter(column(rows, "t"), column(rows, "compute_us"), s=3, color=PHASE_COLOURS[phase], label=phase)
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("compute time [us]")
    time_axis(axes[0], column(log, "compute_us"))
    axes[0].legend()
    axes[0].grid(alpha=0.3)
    data = [column([r for r in log if r["phase"] == p], "compute_us") for p in PHASES]
    labels = [p for p, d in zip(PHASES, data) if d]
    axes[1].boxplot([d for d in data if d], labels=labels, showfliers=False)
    axes[1].set_ylabel("compute time [us]")
    axes[1].set_ylim(bottom=0)
    axes[1].set_title("per phase (no outliers)")
    fig.suptitle("controller compute time per 10 ms step (paper Fig. 6)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def scene_name(campaign_dir):
    """The campaign's scene (the top-level `name:` of its scenario.yaml), or None."""
    try:
        with open(os.path.join(campaign_dir, "scenario.yaml")) as f:
            for line in f:
                if line.startswith("name:"):
                    return line.split(":", 1)[1].split("#", 1)[0].strip().strip("'\"")
    except OSError:
        pass
    return None


def plot_campaign(timing, out, scene=None):
    timing = [r for r in timing if r.get("clock", "wall") == "wall"]  # the wall time; timing.md has the CPU time
    labels = sorted({r["label"] for r in timing}, key=lambda l: int(next(r["row"] for r in timing if r["label"] == l)))
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(labels)), 4.5))
    width = 0.25
    for k, phase in enumerate(PHASES):
        xs, med, lo, hi = [], [], [], []
        for i, label in enumerate(labels):
            r = next((r for r in timing if r["label"] == label and r["phase"] == phase and int(r["steps"]) > 0), None)
            if r is None:
                continue
            xs.append(i + (k - 1) * width)
            med.append(float(r["median_us"]))
            lo.append(float(r["median_us"]) - float(r["p1_us"]))
            hi.append(float(r["p99_us"]) - float(r["median_us"]))
        if xs:
            ax.bar(xs, med, width, yerr=[lo, hi], capsize=3, color=PHASE_COLOURS[phase], label=phase)
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, rotation=20)
    time_axis(ax, [float(r[k]) for r in timing if int(r["steps"]) > 0 for k in ("p1_us", "median_us", "p99_us")])
    ax.set_ylabel("compute time per step [us] (median, p1-p99)")
    title = "controller compute time per flight phase (paper Fig. 6)"
    ax.set_title(f"{title}\nscene: {scene}" if scene else title)
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv):
    if len(argv) == 3 and argv[1] == "--campaign":
        d = argv[2]
        plot_campaign(read_csv(os.path.join(d, "timing.csv")), os.path.join(d, "compute_time.png"), scene_name(d))
        return 0
    if len(argv) != 2 or argv[1].startswith("-"):
        print(__doc__, file=sys.stderr)
        return 2
    d = argv[1]
    log = read_csv(os.path.join(d, "log.csv"))
    scene = read_csv(os.path.join(d, "scene.csv"))
    if not log:
        print("plot_flight.py: empty log", file=sys.stderr)
        return 1
    plot_trajectory(log, scene, os.path.join(d, "trajectory.png"), failure_of(d))
    plot_pixel_error(log, os.path.join(d, "pixel_error.png"))
    plot_compute_time(log, os.path.join(d, "compute_time.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
