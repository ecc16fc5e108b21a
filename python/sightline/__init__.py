"""Sightline from Python: perception-aware NMPC for quadrotors (docs/python.md).

Scenarios as objects (load_scenario, default_scenario, Scenario.validate/save), flights with
their logs as numpy arrays (fly, flight_csv), campaigns on all cores (campaign), the paper's
NMPC step by step (NmpcController: prepare, feedback) and controllers written in Python
(subclass Controller) flown in the closed loop. The compiled part is sightline._sightline.
"""

from ._sightline import *  # noqa: F401,F403
from ._sightline import __version__  # noqa: F401


def set_field(scenario, path, value):
    """Sets a field of `scenario` by its dotted YAML path, e.g. "controller.obstacle_penalty.l1"."""
    *parents, last = path.split(".")
    obj = scenario
    for name in parents:
        obj = getattr(obj, name)
    if not hasattr(obj, last):
        raise ValueError(f"{path}: no such field")
    setattr(obj, last, value)


def get_field(scenario, path):
    """Reads a field of `scenario` by its dotted YAML path."""
    obj = scenario
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj
