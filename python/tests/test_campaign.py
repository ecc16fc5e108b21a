"""campaign() from Python: the same flights.csv and table.md as sightline_campaign for the same
flights and seeds, whatever the thread count, with the GIL released while it flies."""

import threading
import time

import sightline


def cli_table(out_dir):
    """The CLI's table.md less its last line, which points to failures.md (a file only the CLI
    writes): the rest is the table, byte for byte."""
    body, _, footer = (out_dir / "table.md").read_text().rpartition("\n\n")
    assert footer.endswith("failed flight(s), each with the command that flies it again: failures.md\n"), footer
    return body + "\n"


def test_table1_equals_the_cli(run_tool, out_dir):
    run_tool("campaign", "--table", 1, "-n", 2, "-j", 2, "-q", "-o", out_dir)
    c = sightline.campaign(sightline.default_scenario(), flights=2, threads=2, table=1)
    assert c.flights_csv() == (out_dir / "flights.csv").read_text()
    assert c.table_md() == cli_table(out_dir)
    assert len(c.results) == 12 and len(c.rows) == 6
    assert [r.label for r in c.rows][0] == "static"


def test_one_row_from_a_file_equals_the_cli(run_tool, out_dir, scenarios_dir):
    s = sightline.load_scenario(str(scenarios_dir / "paper.yaml"))
    s.name = "crate, moved"  # a comma: the label is a CSV field
    s.seed = 11
    s.dynamic_obstacle.enabled = True
    s.save(str(out_dir / "s.yaml"))
    run_tool("campaign", "-s", out_dir / "s.yaml", "-n", 3, "-j", 1, "-q", "-o", out_dir)
    c = sightline.campaign(s, flights=3, threads=2)
    assert c.rows[0].label == "crate  moved"
    assert c.flights_csv() == (out_dir / "flights.csv").read_text()
    assert c.table_md() == cli_table(out_dir)
    sums = c.summaries()
    assert sums[0].flights == 3
    assert sums[0].failure_rate_pct == 100.0 * sum(r.metrics.failed for r in c.results) / 3


def test_rows_given_as_pairs_fly_the_same_seeds():
    base = sightline.default_scenario()
    other = base.copy()
    other.controller.static_weight = 10.0
    c = sightline.campaign([("base", base), sightline.CampaignRow("heavier", other)], flights=2, threads=2)
    assert [r.label for r in c.rows] == ["base", "heavier"]
    assert [r.seed for r in c.results[:2]] == [r.seed for r in c.results[2:]]
    single = sightline.campaign(base, flights=2, threads=1)
    assert [r.metrics.avg_pixel_error for r in single.results] == [r.metrics.avg_pixel_error for r in c.results[:2]]


def test_campaign_releases_the_gil():
    ticks = 0
    done = threading.Event()

    def count():
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    start = time.monotonic()
    sightline.campaign(sightline.default_scenario(), flights=4, threads=2)
    elapsed = time.monotonic() - start
    done.set()
    t.join()
    # With the GIL held for the whole campaign the counter could not run at all.
    assert ticks > 0.02 * elapsed / 0.001, (ticks, elapsed)


def test_bad_options_are_value_errors():
    import pytest

    with pytest.raises(ValueError, match="CampaignOptions.flights = -1"):
        sightline.campaign(sightline.default_scenario(), flights=-1)
    s = sightline.default_scenario()
    s.vehicle.body_radius = -1
    with pytest.raises(ValueError, match="vehicle.body_radius = -1"):
        sightline.campaign(s, flights=1)


def test_progress_is_reported_up_to_the_total():
    seen = []
    sightline.campaign(sightline.default_scenario(), flights=3, threads=2, progress=lambda d, n: seen.append((d, n)))
    assert seen and seen[-1] == (3, 3)
    assert all(n == 3 and 0 <= d <= 3 for d, n in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_an_exception_in_progress_is_raised_after_the_campaign():
    import pytest

    def bad(done, total):
        raise KeyError("stop")

    with pytest.raises(KeyError, match="stop"):
        sightline.campaign(sightline.default_scenario(), flights=2, threads=2, progress=bad)
