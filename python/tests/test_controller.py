"""Controllers from Python: the paper's NMPC step by step (prepare, feedback), and controllers
written in Python flown in the closed loop through the Controller trampoline."""

import math

import numpy as np
import pytest

import sightline
from conftest import without_column


class StepByStep(sightline.Controller):
    """The paper's NMPC driven from Python one phase at a time: what fly() flies by default."""

    def __init__(self, scenario):
        super().__init__()
        self.nmpc = sightline.NmpcController(scenario)
        self.summaries = []

    def reset(self, obs):
        self.nmpc.reset(obs)

    def step(self, obs):
        self.nmpc.observe(obs)
        self.nmpc.prepare()
        command, summary = self.nmpc.feedback(obs.state)
        self.summaries.append(summary)
        return sightline.ControlResult(command, summary.status, summary.source, summary.qp_iterations)

    def planned_position(self, lead_time):
        return self.nmpc.planned_position(lead_time)


def test_step_by_step_nmpc_flies_the_same_flight_as_fly():
    s = sightline.default_scenario()
    s.dynamic_obstacle.enabled = True  # planned_position() places the cube: it must match too
    s.goals.count = 2
    reference = sightline.fly(s, seed=4)
    ours = StepByStep(s)
    log = sightline.fly(s, seed=4, controller=ours)
    assert len(ours.summaries) == len(log) == len(reference)
    np.testing.assert_array_equal(ours.summaries[0].command, reference.command[0])
    assert without_column(sightline.flight_csv(log), "compute_us") == without_column(
        sightline.flight_csv(reference), "compute_us"
    )


def test_feedback_returns_the_command_and_the_summary():
    s = sightline.default_scenario()
    nmpc = sightline.NmpcController(s)
    goal = sightline.Goal([3.0, 0.0, 2.5], 0.0)
    x = np.zeros(9)
    x[:3] = [1.0, 0.0, 1.0]
    nmpc.reset(sightline.Observation.of_scenario(s, x, goal))
    nmpc.prepare()
    command, summary = nmpc.feedback(x)
    assert command.shape == (4,) and np.isfinite(command).all()
    assert str(summary.status) == "solved" and str(summary.source) == "optimal"
    assert summary.qp_iterations >= 0 and summary.timing.total_us > 0
    for k in ("objective", "stationarity", "defect", "constraint_violation"):
        assert math.isfinite(getattr(summary, k))
    assert summary.objective > 0  # the goal is 2 m away
    assert command[0] > 0  # thrust
    assert nmpc.states.shape == (s.controller.horizon + 1, 9)
    assert nmpc.inputs.shape == (s.controller.horizon, 4)
    # The QP's step is applied by the next prepare(): then the plan climbs towards the goal.
    assert (nmpc.states[:, 2] == x[2]).all()
    nmpc.prepare()
    assert nmpc.states[-1, 2] > x[2] + 0.1
    with pytest.raises(ValueError, match=r"^x = 3 numbers: must be the 9 states"):
        nmpc.feedback(np.zeros(3))


def test_prepare_and_feedback_need_the_real_time_iteration():
    s = sightline.default_scenario()
    s.controller.iterations_per_step = 3
    nmpc = sightline.NmpcController(s)
    with pytest.raises(ValueError, match="controller.iterations_per_step"):
        nmpc.prepare()


class HoverPd(sightline.Controller):
    """A PD position controller: (thrust [m/s^2], roll, pitch, yaw rate) from the goal error."""

    def __init__(self, kp=2.0, kd=2.5):
        super().__init__()
        self.kp, self.kd = kp, kd
        self.steps = 0

    def reset(self, obs):
        self.steps = 0

    def step(self, obs):
        self.steps += 1
        x = obs.state
        p, v, yaw = x[:3], x[3:6], x[8]
        a = self.kp * (obs.goal.position - p) - self.kd * v
        a = np.clip(a, -3.0, 3.0)
        a[2] += 9.81
        c, s = math.cos(yaw), math.sin(yaw)
        ax, ay = c * a[0] + s * a[1], -s * a[0] + c * a[1]  # in the yawed frame
        pitch = math.atan2(ax, a[2])
        roll = math.atan2(-ay, math.hypot(ax, a[2]))
        yaw_rate = 1.0 * math.remainder(obs.goal.yaw - yaw, 2 * math.pi)
        return [float(np.linalg.norm(a)), roll, pitch, yaw_rate]


def pd_scenario():
    s = sightline.default_scenario()
    s.obstacles = []
    s.goals.list = [[3.0, 0.5]]
    s.goals.start_at_random_goal = False
    return s


def test_python_pd_controller_flies_and_is_judged():
    s = pd_scenario()
    pd = HoverPd()
    log = sightline.fly(s, seed=1, controller=pd)
    assert pd.steps == len(log) == 1000
    assert not log.metrics.failed, str(log.metrics.failure)
    assert log.metrics.goals_reached == 1
    assert np.linalg.norm(log.position[-1] - log.goals[0]["position"]) < 0.1
    assert (log.status == "solved").all() and (log.source == "optimal").all()


def test_a_wrong_python_controller_fails_the_flight():
    class Upside(HoverPd):
        def step(self, obs):
            t, roll, pitch, yaw_rate = super().step(obs)
            return [t, -roll, -pitch, yaw_rate]  # tilts away from the goal

    s = pd_scenario()
    log = sightline.fly(s, seed=1, controller=Upside())
    assert log.metrics.failed or log.metrics.goals_reached == 0


def test_exception_in_step_stops_the_flight_and_is_raised_after_it():
    class Broken(HoverPd):
        def step(self, obs):
            if obs.t >= 0.5:
                return 1 / 0
            return super().step(obs)

    with pytest.raises(RuntimeError, match=r"controller\.step\(\) raised at t = 0\.50 s") as e:
        sightline.fly(pd_scenario(), seed=1, controller=Broken())
    assert isinstance(e.value.__cause__, ZeroDivisionError)
    # The flight up to there comes with the error: it stopped at the step that raised.
    assert len(e.value.log) == 51 and str(e.value.log.metrics.failure) == "non_finite_command"
    assert e.value.log.t[-1] == pytest.approx(0.5)
    # The same object flies again once fixed; the kept error does not leak into the next flight.
    ok = HoverPd()
    assert not sightline.fly(pd_scenario(), seed=1, controller=ok).metrics.failed


def test_bad_return_value_is_a_clear_error():
    class Short(HoverPd):
        def step(self, obs):
            return [9.81, 0.0]

    with pytest.raises(RuntimeError, match=r"controller\.step\(\) raised at t = 0\.00 s") as e:
        sightline.fly(pd_scenario(), seed=1, controller=Short())
    assert isinstance(e.value.__cause__, TypeError)


def test_missing_super_init_is_a_type_error():
    class NoInit(sightline.Controller):
        def __init__(self):
            pass

        def step(self, obs):
            return [9.81, 0, 0, 0]

    with pytest.raises(TypeError):
        sightline.fly(pd_scenario(), seed=1, controller=NoInit())


def test_observation_carries_the_scenes_detections():
    seen = []

    class Recorder(HoverPd):
        def step(self, obs):
            seen.append(obs)
            return super().step(obs)

    s = sightline.default_scenario()
    s.noise.obstacle = 0.0
    sightline.fly(s, seed=1, controller=Recorder(), max_steps=3)
    assert len(seen) == 3
    assert seen[0].new_goal and not seen[1].new_goal
    assert len(seen[0].obstacles) == 4
    np.testing.assert_array_equal(seen[0].obstacles[2].position, s.obstacles[2].center)
    np.testing.assert_array_equal(seen[0].target, s.target.position)
    assert seen[0].state.shape == (9,)


def test_the_cpp_nmpc_object_flies_as_a_controller():
    s = sightline.default_scenario()
    log = sightline.fly(s, seed=6, controller=sightline.NmpcController(s))
    assert without_column(sightline.flight_csv(log), "compute_us") == without_column(
        sightline.flight_csv(sightline.fly(s, seed=6)), "compute_us"
    )
