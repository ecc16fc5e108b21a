"""Scenarios from Python: every field readable and writable, YAML round trips, and the C++
validation's errors as ValueError naming the field."""

import numpy as np
import pytest

import sightline


def test_default_scenario_fields_read_as_in_cpp():
    s = sightline.default_scenario()
    assert s.name == "paper"
    assert [b.name for b in s.obstacles] == ["pole_left", "pole_right", "bar_low", "bar_high"]
    np.testing.assert_array_equal(s.obstacles[0].center, [1.0, 0.45, 2.0])
    np.testing.assert_array_equal(s.target.position, [10.0, 0.0, 1.0])
    assert s.vehicle.body_radius == 0.32
    assert s.controller.q_stage.shape == (9,)
    assert s.controller.u_lb.shape == (4,)
    assert str(s.controller.obstacle_mode) == "soft"
    assert str(s.dynamic_obstacle.direction) == "per_axis"
    assert s.noise.obstacle == 0.02
    assert s.controller.obstacle_penalty.l1 == 3e3


def test_fields_change_in_place_and_round_trip_through_yaml(tmp_path):
    s = sightline.default_scenario()
    s.vehicle.start[2] = 0.25  # a numpy view into the scenario
    s.obstacles[1].center = [2.0, -0.5, 2.0]
    s.obstacles.append(sightline.BoxObstacle("crate", [4.0, 1.0, 0.5], [1.0, 1.0, 1.0]))
    s.goals.list = [[3.0, 0.5], [4.0, -0.5]]
    s.controller.obstacle_mode = "hard"  # enums take their names
    s.controller.solver.qp_method = sightline.QpMethod.stagewise
    s.controller.obstacle_penalty.l1 = 250.0
    s.controller.q_stage[0] = 7.0
    s.controller.speed_margin = 0.15
    s.controller.avoidance_shape = "inverse_squared"
    s.dynamic_obstacle.enabled = True
    s.seed = 42
    assert s.vehicle.start[2] == 0.25
    assert s.obstacles[1].center[2] == 2.0 and s.obstacles[1].center[1] == -0.5
    assert len(s.obstacles) == 5
    s.validate()

    path = tmp_path / "s.yaml"
    s.save(str(path))
    t = sightline.load_scenario(str(path))
    assert t.to_yaml() == s.to_yaml()
    assert t.vehicle.start[2] == 0.25
    assert t.obstacles[4].name == "crate"
    assert str(t.controller.obstacle_mode) == "hard"
    assert str(t.controller.solver.qp_method) == "stagewise"
    assert t.controller.obstacle_penalty.l1 == 250.0
    assert t.controller.q_stage[0] == 7.0
    assert t.controller.speed_margin == 0.15
    assert str(t.controller.avoidance_shape) == "inverse_squared"
    np.testing.assert_array_equal(t.goals.list[1], [4.0, -0.5])
    assert t.seed == 42


def test_copy_is_independent():
    s = sightline.default_scenario()
    c = s.copy()
    c.vehicle.body_radius = 0.5
    c.obstacles[0].center[0] = 9.0
    assert s.vehicle.body_radius == 0.32
    assert s.obstacles[0].center[0] == 1.0


def test_bad_field_raises_value_error_naming_it():
    s = sightline.default_scenario()
    s.vehicle.body_radius = -1
    with pytest.raises(ValueError) as e:
        s.validate()
    # The C++ InvalidArgument's message, word for word.
    assert str(e.value) == "vehicle.body_radius = -1: must be > 0"
    assert e.value.field == "vehicle.body_radius"
    assert isinstance(e.value, sightline.InvalidArgument)


@pytest.mark.parametrize(
    "field,value,message",
    [
        ("controller.horizon", 0, "controller.horizon = 0: must lie in [1, 100]"),
        ("controller.obstacle_penalty.l2", 0.0, "controller.obstacle_penalty.l2 = 0: must be > 0"),
        ("controller.speed_margin", -0.5, "controller.speed_margin = -0.5: must be >= 0"),
        ("dynamic_obstacle.jump_fraction", 2.0, "dynamic_obstacle.jump_fraction = 2: must lie in [0, 1]"),
        ("durations.plant_dt", 0.003,
         "durations.plant_dt = 0.003: must divide controller.control_period = 0.01 exactly"),
    ],
)
def test_validation_messages_are_the_cpp_ones(field, value, message):
    s = sightline.default_scenario()
    sightline.set_field(s, field, value)
    with pytest.raises(ValueError) as e:
        s.validate()
    assert str(e.value) == message


def test_fly_validates_too():
    s = sightline.default_scenario()
    s.controller.dt = -0.1
    with pytest.raises(ValueError, match=r"^controller\.dt = -0\.1: must be > 0$"):
        sightline.fly(s, seed=1)


def test_bad_scenario_file_names_file_and_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("vehicle:\n  body_radius: -2\n")
    with pytest.raises(ValueError) as e:
        sightline.load_scenario(str(path))
    assert isinstance(e.value, sightline.ScenarioError)
    assert e.value.key == "vehicle.body_radius"
    assert "bad.yaml" in str(e.value) and "vehicle.body_radius" in str(e.value)


def test_unknown_enum_name_is_a_value_error():
    s = sightline.default_scenario()
    with pytest.raises(ValueError, match="^controller.obstacle_mode = .sometimes.: must be one of off, hard, soft$"):
        s.controller.obstacle_mode = "sometimes"
    assert str(s.controller.obstacle_mode) == "soft"


def test_paper_yaml_is_the_default_scene(scenarios_dir):
    s = sightline.load_scenario(str(scenarios_dir / "paper.yaml"))
    assert [b.name for b in s.obstacles] == [b.name for b in sightline.default_scenario().obstacles]
