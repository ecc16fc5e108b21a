"""The demo scenario shows what the library does (examples/scenarios/demo.yaml): its flight
succeeds, passes the boxes within 1 m, and evades a moving cube that was in its way. Flies it
with and without the cube (sightline_fly --no-plots --no-replay) and checks summary.txt and
log.csv: without the cube the vehicle's path would pass the cube's centre within 0.45 m (the
cube is in the way), with it the vehicle keeps clear of the cube; the target stays in the image.

    /usr/bin/python3 demo_test.py SIGHTLINE_FLY DEMO_YAML OUT_DIR
"""
import csv
import math
import os
import re
import subprocess
import sys


def fly(fly_bin, scenario, out, *extra):
    run = subprocess.run([fly_bin, "-s", scenario, "--no-plots", "--no-replay", "-o", out, *extra],
                         capture_output=True, text=True)
    with open(os.path.join(out, "log.csv")) as f:
        log = list(csv.DictReader(f))
    with open(os.path.join(out, "summary.txt")) as f:
        summary = f.readline().strip()
    return run.returncode, summary, log


def finite(x):
    try:
        return math.isfinite(float(x))
    except ValueError:
        return False


def main(argv):
    fly_bin, scenario, out = argv[1:4]
    os.makedirs(out, exist_ok=True)
    problems = []
    rc, summary, log = fly(fly_bin, scenario, os.path.join(out, "demo"))
    print(summary)
    if rc != 0 or not summary.startswith("ok ") or "failure none" not in summary:
        problems.append(f"the demo flight did not succeed (exit {rc})")
    m = re.search(r"goals (\d+)/(\d+)", summary)
    if not m or m.group(1) != m.group(2):
        problems.append("not every goal was reached")
    m = re.search(r"min clearance (-?[0-9.]+) m", summary)
    if not m or not 0.0 < float(m.group(1)) < 1.0:
        problems.append("the minimum clearance is not in (0, 1) m: no obstacle passed within 1 m")
    duration = float(log[-1]["t"]) if log else 0.0
    if not 10.0 <= duration <= 20.0:
        problems.append(f"the flight lasts {duration:.1f} s, not 10 to 20 s")
    # The target in view: its image point inside the 752 x 480 px image at every step.
    if any(abs(float(r["pixel_u"])) > 376 or abs(float(r["pixel_v"])) > 240 for r in log):
        problems.append("the target left the image")
    cube = [r for r in log if finite(r["dyn_x"])]
    if not cube:
        problems.append("no moving cube in the flight")
    elif min(float(r["dynamic_clearance"]) for r in cube) <= 0.0:
        problems.append("the vehicle touched the cube")
    # The same flight without the cube (the spawner draws from its own stream: the same goals).
    with open(scenario) as f:
        text = f.read()
    if text.count("  enabled: true") != 1:
        problems.append(f"{scenario}: expected one 'enabled: true' (dynamic_obstacle.enabled)")
    no_cube = os.path.join(out, "no_cube.yaml")
    with open(no_cube, "w") as f:
        f.write(text.replace("  enabled: true", "  enabled: false"))
    _, _, log0 = fly(fly_bin, no_cube, os.path.join(out, "no_cube"))
    by_t = {r["t"]: r for r in log0}
    nearest = min((math.dist([float(r[k]) for k in ("dyn_x", "dyn_y", "dyn_z")],
                             [float(by_t[r["t"]][k]) for k in ("px", "py", "pz")])
                   for r in cube if r["t"] in by_t), default=math.inf)
    print(f"without evasion the path would pass the cube's centre within {nearest:.3f} m")
    if not nearest < 0.45:
        problems.append(f"the cube was not in the way: without it the path passes {nearest:.3f} m from it")
    for p in problems:
        print("FAILED:", p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
