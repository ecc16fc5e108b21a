#!/usr/bin/python3
"""The replay page in a real browser (ctest label "browser"; docs/replay.md).

Flies a short flight with the moving cube (sightline_fly), opens its replay.html from a
file:// URL in Debian's headless Chromium at #step=K, and checks: no JavaScript error, the
scene holds what the scenario and the log say it should (the page's test hook), the figures
shown are those of log.csv's row K (computed here from the CSV), playing from step 0 moves on
and shows the figures of the step it reached, and a screenshot that is not blank. Exits
non-zero, saying why, on any of these; Chromium missing is a failure too (the quick start
installs it).

usage: replay_browser_test.py SIGHTLINE_FLY CHROMIUM OUT_DIR SCREENSHOT_PNG
"""
import csv
import html
import json
import math
import os
import re
import shutil
import subprocess
import sys

STEP = 120  # after the cube appeared (0.2 s), while it is in flight
WINDOW = (1400, 900)


def fail(message):
    print(f"replay_browser_test: FAIL: {message}", file=sys.stderr)
    sys.exit(1)


def chromium(binary, profile, *args, budget_ms=5000):
    cmd = [binary, "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--no-first-run", "--disable-extensions", f"--user-data-dir={profile}",
           f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--virtual-time-budget={budget_ms}", *args]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if run.returncode != 0:
        fail(f"chromium exited {run.returncode}: {' '.join(cmd)}\n{run.stderr[-2000:]}")
    return run.stdout


def yaml_number(text, key):
    """The first `key: number` of the scenario file sightline_fly wrote."""
    m = re.search(rf"^\s*{key}:\s*([-0-9.e+]+)", text, re.M)
    if not m:
        fail(f"scenario.yaml has no {key}")
    return float(m.group(1))


def shown(dom, field):
    m = re.search(rf'<td id="f-{field}">([^<]*)</td>', dom)
    if not m:
        fail(f"the page shows no #f-{field}")
    return html.unescape(m.group(1))


def number(text, field):
    m = re.match(r"(-?[0-9.]+)", text)
    if not m:
        fail(f"#f-{field} shows '{text}', not a number")
    return float(m.group(1))


TOLERANCE = {"pixel": 0.051, "clearance": 0.0006, "compute": 0.51, "time": 0.0051}  # the digits shown


def figures(r):
    """The step's figures from its log.csv row, as the page should show them."""
    return {"pixel": float(r["pixel_error"]),
            "clearance": min(float(r["static_clearance"]), float(r["dynamic_clearance"])),
            "compute": float(r["compute_us"]), "time": float(r["t"])}


def check_no_errors(dom):
    """The page reported no JavaScript error and got ready."""
    errors = re.search(r'<pre id="errors">(.*?)</pre>', dom, re.S)
    if errors is None or errors.group(1).strip():
        fail(f"the page reported JavaScript errors: {html.unescape(errors.group(1)) if errors else '(no #errors)'}")
    if "<title>Sightline replay: ready</title>" not in dom:
        fail(f"the page did not get ready: {re.search(r'<title>(.*?)</title>', dom).group(1)}")


def check_figures(dom, rows, k):
    """The figures the page shows are log.csv's row k."""
    for field, value in figures(rows[k]).items():
        got = number(shown(dom, field), field)
        if abs(got - value) > TOLERANCE[field]:
            fail(f"step {k}: #f-{field} shows {got}, log.csv row {k} says {value}")
    row = rows[k]
    for field, value in {"phase": row["phase"], "status": f"{row['status']} ({row['source']})",
                         "step": f"{k} of {len(rows) - 1}"}.items():
        if shown(dom, field) != value:
            fail(f"step {k}: #f-{field} shows '{shown(dom, field)}', log.csv row {k} says '{value}'")


def main():
    if len(sys.argv) != 5:
        fail(__doc__.strip().splitlines()[-1])
    fly, browser, out, screenshot = sys.argv[1:]
    if not shutil.which(browser):
        fail(f"'{browser}' not found: the browser test needs Debian's chromium "
             "(bash cmake/quickstart.sh installs it: apt-get install --no-install-recommends chromium)")
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    flight = os.path.join(out, "flight")
    run = subprocess.run([fly, "--no-plots", "--dynamic-delay", "0.2", "-o", flight], capture_output=True, text=True)
    if run.returncode not in (0, 1):  # 1: the flight failed, which is still a flight to replay
        fail(f"sightline_fly exited {run.returncode}: {run.stderr}")
    page = os.path.join(flight, "replay.html")
    with open(os.path.join(flight, "log.csv")) as f:
        rows = list(csv.DictReader(f))
    with open(os.path.join(flight, "scenario.yaml")) as f:
        scenario = f.read()
    with open(os.path.join(flight, "scene.csv")) as f:
        scene = list(csv.DictReader(f))
    boxes = sum(r["kind"] == "box" for r in scene)
    spawns = sum(r["kind"] == "spawn" for r in scene)
    nodes = int(yaml_number(scenario, "horizon")) + 1
    if spawns == 0:
        fail("the flight has no moving cube: the test would not see one")
    if len(rows) <= STEP:
        fail(f"the flight has {len(rows)} steps, fewer than {STEP + 1}")

    dom = chromium(browser, os.path.join(out, "profile"), "--dump-dom", f"file://{os.path.abspath(page)}#step={STEP}")
    with open(os.path.join(out, "dom.html"), "w") as f:
        f.write(dom)
    check_no_errors(dom)

    # The scene, from the page's hook, against the scenario and the log.
    m = re.search(r'<pre id="test-summary"[^>]*>(.*?)</pre>', dom, re.S)
    if not m or not m.group(1):
        fail("the page wrote no #test-summary")
    summary = json.loads(html.unescape(m.group(1)))
    row = rows[STEP]
    cube_now = math.isfinite(float(row["dyn_x"]))
    failed = run.returncode == 1
    expected = {"steps": len(rows), "step": STEP, "boxes": boxes, "ellipsoids": boxes + spawns, "vehicle": 1,
                "cube": 1, "cube_visible": cube_now, "target": 1, "horizon_points": nodes, "errors": 0,
                "failure": int(failed)}
    for key, want in expected.items():
        if summary.get(key) != want:
            fail(f"scene: {key} is {summary.get(key)}, expected {want} (summary {summary})")
    if summary.get("cube_paths", 0) < 1:
        fail(f"scene: no path of the moving cube (summary {summary})")

    check_figures(dom, rows, STEP)
    # The check tells steps apart: row 0's pixel error is not row STEP's.
    if abs(figures(rows[0])["pixel"] - figures(rows[STEP])["pixel"]) <= TOLERANCE["pixel"]:
        fail("rows 0 and STEP have the same pixel error: pick another STEP")

    # Playing from step 0 moves on, and the step it stopped at shows that step's figures.
    played = chromium(browser, os.path.join(out, "profile"), "--dump-dom",
                      f"file://{os.path.abspath(page)}#step=0&play", budget_ms=2000)
    m = re.match(r"(\d+) of ", shown(played, "step"))
    if not m or int(m.group(1)) == 0:
        fail(f"#play did not move on from step 0: #f-step shows '{shown(played, 'step')}'")
    check_no_errors(played)
    check_figures(played, rows, int(m.group(1)))
    print(f"replay_browser_test: played from step 0 to step {m.group(1)}: its figures match log.csv")

    # A screenshot, not blank: several colours, a fair share of pixels off the background,
    # and the 3D view (left of the side panel) drawn, not just the page around it.
    png = os.path.join(out, "replay.png")
    chromium(browser, os.path.join(out, "profile"), f"--screenshot={png}",
             f"file://{os.path.abspath(page)}#step={STEP}")
    import matplotlib.image  # only here: the checks above need no matplotlib
    import numpy as np
    img = matplotlib.image.imread(png)[:, :, :3]
    if img.shape[:2] != (WINDOW[1], WINDOW[0]):
        fail(f"screenshot is {img.shape[1]} x {img.shape[0]}, not {WINDOW[0]} x {WINDOW[1]}")
    for name, region in {"page": img, "3D view": img[60:-60, :800]}.items():
        quantised = (region * 255).astype(np.uint8).reshape(-1, 3)
        colours, counts = np.unique(quantised, axis=0, return_counts=True)
        off = 1.0 - counts.max() / counts.sum()
        print(f"replay_browser_test: {name}: {len(colours)} colours, {100 * off:.1f} % off the background")
        if len(colours) < 20 or off < 0.05:
            fail(f"screenshot's {name} looks blank: {len(colours)} colours, {100 * off:.1f} % off the background")
    shutil.copyfile(png, screenshot)
    size = os.path.getsize(page)
    print(f"replay_browser_test: ok: {page} ({size / 1e6:.2f} MB), step {STEP} figures match log.csv, "
          f"scene {summary}, screenshot {screenshot}")


if __name__ == "__main__":
    main()
