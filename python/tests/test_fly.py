"""fly() from Python: the log as numpy arrays and the same log.csv as sightline_fly, byte for
byte apart from the compute_us column (wall-clock time, different in every run)."""

import numpy as np
import pytest

import sightline
from conftest import without_column


def cli_log(run_tool, out_dir, *args):
    run_tool("fly", "--no-plots", "--no-replay", "-o", out_dir, *args)
    return (out_dir / "log.csv").read_text()


def test_log_equals_the_cli_log(run_tool, out_dir):
    cli = cli_log(run_tool, out_dir, "--seed", 7)
    log = sightline.fly(sightline.default_scenario(), seed=7)
    ours = sightline.flight_csv(log)
    assert ours.splitlines()[0] == cli.splitlines()[0]
    assert len(ours.splitlines()) == len(cli.splitlines()) == len(log) + 1
    assert without_column(ours, "compute_us") == without_column(cli, "compute_us")


def test_log_with_the_moving_cube_equals_the_cli_log(run_tool, out_dir):
    cli = cli_log(run_tool, out_dir, "--seed", 3, "--goals", 2, "--dynamic-delay", 0.4)
    s = sightline.default_scenario()
    s.goals.count = 2
    s.dynamic_obstacle.enabled = True
    s.dynamic_obstacle.delay = 0.4
    log = sightline.fly(s, seed=3)
    assert len(log.spawns) >= 1
    assert without_column(sightline.flight_csv(log), "compute_us") == without_column(cli, "compute_us")


def test_seed_defaults_to_the_scenarios(run_tool, out_dir):
    s = sightline.default_scenario()
    s.seed = 5
    s.save(str(out_dir / "s.yaml"))
    cli = cli_log(run_tool, out_dir, "-s", out_dir / "s.yaml")
    assert without_column(sightline.flight_csv(sightline.fly(s)), "compute_us") == without_column(cli, "compute_us")


def test_columns_are_numpy_arrays_matching_the_csv():
    log = sightline.fly(sightline.default_scenario(), seed=2)
    n = len(log)
    assert n == 1000  # one goal of 10 s at 100 Hz
    assert log.position.shape == (n, 3) and log.velocity.shape == (n, 3) and log.euler.shape == (n, 3)
    assert log.command.shape == (n, 4) and log.pixel.shape == (n, 2)
    assert log.t.shape == (n,) and log.compute_us.shape == (n,)
    np.testing.assert_allclose(np.diff(log.t), 0.01, atol=1e-12)
    assert (log.compute_us > 0).all()
    assert set(log.phase) <= {"planning", "steady", "emergency"}
    assert log.status[0] == "solved"
    cols = log.columns()
    assert set(cols) >= {"t", "position", "command", "static_clearance", "dynamic_clearance", "status", "phase"}
    # The CSV's numbers are these arrays' (6 significant digits).
    rows = [line.split(",") for line in sightline.flight_csv(log).splitlines()]
    header = rows[0]
    csv = np.array([[float(r[header.index(k)]) for k in ("px", "py", "pz", "cmd_thrust")] for r in rows[1:]])
    np.testing.assert_allclose(csv[:, :3], log.position, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(csv[:, 3], log.command[:, 0], rtol=1e-5)
    np.testing.assert_allclose(
        np.array([float(r[header.index("static_clearance")]) for r in rows[1:]]), log.static_clearance, rtol=1e-5
    )


def test_metrics_are_the_flights():
    log = sightline.fly(sightline.default_scenario(), seed=2)
    m = log.metrics
    assert not m.failed and str(m.failure) == "none"
    assert m.steps == len(log) and m.goals_given == 1
    assert m.goals_reached == 1
    np.testing.assert_allclose(m.avg_pixel_error, np.linalg.norm(log.pixel, axis=1).mean(), rtol=1e-9)
    np.testing.assert_allclose(m.max_pixel_error, np.linalg.norm(log.pixel, axis=1).max(), rtol=1e-9)
    assert m.min_clearance == log.static_clearance.min()
    assert m.timing["planning"].steps + m.timing["steady"].steps + m.timing["emergency"].steps == len(log)
    assert "ok" in sightline.flight_summary(log) or "none" in sightline.flight_summary(log)


def test_replay_page_is_written(out_dir):
    path = out_dir / "replay.html"
    log = sightline.fly(sightline.default_scenario(), seed=1, replay=str(path), max_steps=50)
    assert len(log) == 50
    page = path.read_text()
    assert page.startswith("<!DOCTYPE html>") or page.lstrip().lower().startswith("<!doctype html>")
    assert len(page) > 100_000  # three.js is inlined


def test_write_replay_without_plans(out_dir):
    s = sightline.default_scenario()
    log = sightline.fly(s, seed=1, max_steps=20)
    sightline.write_replay(str(out_dir / "r.html"), s, log)
    assert len((out_dir / "r.html").read_text()) > 100_000


def test_random_scene_flight_logs_the_scene_it_drew():
    s = sightline.default_scenario()
    s.scene.sampler = "random"
    s.scene.boxes = 1
    s.obstacles.clear()
    s.validate()
    a = sightline.fly(s, seed=4, max_steps=20)
    b = sightline.fly(s, seed=4, max_steps=20)
    c = sightline.fly(s, seed=5, max_steps=20)
    assert [o.name for o in a.obstacles] == ["pole0", "pole1", "bar0", "bar1", "box0"]
    assert [list(o.center) for o in a.obstacles] == [list(o.center) for o in b.obstacles]
    assert [list(o.center) for o in a.obstacles] != [list(o.center) for o in c.obstacles]
    np.testing.assert_array_equal(a.position, b.position)
    with pytest.raises(ValueError, match="scene.min_free_fraction"):
        s.scene.min_free_fraction = 2.0
        s.validate()
