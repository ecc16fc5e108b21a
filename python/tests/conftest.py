"""Shared fixtures of the Python tests (run by ctest, label "python": python/CMakeLists.txt).

The environment gives the tools to compare with and a scratch folder: SIGHTLINE_FLY,
SIGHTLINE_CAMPAIGN, SIGHTLINE_SCENARIOS, SIGHTLINE_TEST_OUT; PYTHONPATH finds the module.
"""

import os
import pathlib
import subprocess

import pytest


def _env(name):
    value = os.environ.get(name)
    if not value:
        pytest.fail(f"{name} is not set: run these tests through ctest (python/CMakeLists.txt)")
    return value


@pytest.fixture
def out_dir(request):
    """A fresh folder under SIGHTLINE_TEST_OUT named after the test."""
    path = pathlib.Path(_env("SIGHTLINE_TEST_OUT")) / request.node.name
    if path.exists():
        for p in sorted(path.rglob("*"), reverse=True):
            p.unlink() if p.is_file() else p.rmdir()
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture
def run_tool():
    """Runs sightline_fly or sightline_campaign; fails the test, with the tool's stderr, if it fails."""

    def run(tool, *args, ok=(0,)):
        exe = _env({"fly": "SIGHTLINE_FLY", "campaign": "SIGHTLINE_CAMPAIGN"}[tool])
        r = subprocess.run([exe, *map(str, args)], capture_output=True, text=True, check=False)
        assert r.returncode in ok, f"{exe} {' '.join(map(str, args))} exited {r.returncode}:\n{r.stderr}"
        return r

    return run


@pytest.fixture
def scenarios_dir():
    return pathlib.Path(_env("SIGHTLINE_SCENARIOS"))


def without_column(csv_text, name):
    """The CSV with one column removed (compute_us differs from run to run)."""
    lines = csv_text.splitlines()
    header = lines[0].split(",")
    assert name in header, f"no column {name} in {header}"
    i = header.index(name)
    return "\n".join(",".join(f for j, f in enumerate(line.split(",")) if j != i) for line in lines) + "\n"
