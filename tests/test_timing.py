"""Timing layer: TOPP-RA path timing and ruckig point-to-point moves against values worked
out here (trapezoid/triangle times, limits evaluated on the sampled trajectories)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from demo2prog.timing import (
    JointLimits,
    TimingError,
    point_to_point,
    scaled_limits,
    time_optimal,
    time_scaled_limits,
)

MARGIN = 1e-3  # relative slack on limits along sampled trajectories
DT = 1e-3


def rest_to_rest_time(distance: float, speed: float, acceleration: float) -> float:
    """Minimum time of a jerk-free rest-to-rest move: trapezoid or triangle."""
    if distance >= speed**2 / acceleration:
        return distance / speed + speed / acceleration
    return 2.0 * np.sqrt(distance / acceleration)


def line_bounds(direction: np.ndarray, limits: JointLimits) -> tuple[float, float]:
    """Path speed and acceleration bounds along a unit joint-space direction."""
    moving = np.abs(direction) > 0
    speed = np.min(limits.velocity[moving] / np.abs(direction[moving]))
    accel = np.min(limits.acceleration[moving] / np.abs(direction[moving]))
    return float(speed), float(accel)


def smooth_path(n: int, dof: int, seed: int = 0) -> np.ndarray:
    """Waypoints of a smooth joint curve (sums of sines)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)[:, None]
    amplitude, frequency, phase = rng.uniform(0.3, 1.2, dof), rng.uniform(0.5, 2.0, dof), rng.uniform(0, np.pi, dof)
    return amplitude * np.sin(2 * np.pi * frequency * s + phase)


def assert_within_limits(qd: np.ndarray, qdd: np.ndarray, limits: JointLimits) -> None:
    assert np.all(np.abs(qd) <= limits.velocity * (1 + MARGIN)), np.max(np.abs(qd) / limits.velocity)
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + MARGIN)), np.max(np.abs(qdd) / limits.acceleration)


SIX = JointLimits(velocity=[2.0, 2.0, 2.5, 3.0, 3.0, 4.0], acceleration=[4.0, 4.0, 6.0, 8.0, 8.0, 10.0], jerk=[40.0, 40.0, 60.0, 80.0, 80.0, 100.0])


# --- limits --------------------------------------------------------------------------------


def test_joint_limits_validate_and_convert():
    limits = JointLimits([1, 2], [3, 4], [5, 6])
    assert limits.dof == 2 and limits.velocity.dtype == float
    with pytest.raises(ValueError):
        JointLimits([1, 2], [3], [5, 6])
    with pytest.raises(ValueError):
        JointLimits([1, 0], [3, 4], [5, 6])
    with pytest.raises(ValueError):
        JointLimits([1, np.inf], [3, 4], [5, 6])


def test_limits_from_robot_take_urdf_velocities():
    class Robot:
        velocity = np.array([3.14, 3.14, 6.28])

    limits = JointLimits.from_robot(Robot(), acceleration=5.0, jerk=[50.0, 50.0, 80.0])
    np.testing.assert_array_equal(limits.velocity, [3.14, 3.14, 6.28])
    np.testing.assert_array_equal(limits.acceleration, [5.0, 5.0, 5.0])
    np.testing.assert_array_equal(limits.jerk, [50.0, 50.0, 80.0])


def test_scaled_limits():
    half = scaled_limits(SIX, 0.5, 0.25)
    np.testing.assert_allclose(half.velocity, SIX.velocity * 0.5)
    np.testing.assert_allclose(half.acceleration, SIX.acceleration * 0.25)
    np.testing.assert_allclose(half.jerk, SIX.jerk * 0.25)
    np.testing.assert_allclose(scaled_limits(SIX, 0.5, 0.25, 0.1).jerk, SIX.jerk * 0.1)
    slow = time_scaled_limits(SIX, 0.5)
    np.testing.assert_allclose([slow.velocity[0], slow.acceleration[0], slow.jerk[0]], [1.0, 1.0, 5.0])
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(ValueError):
            scaled_limits(SIX, bad, 0.5)


def test_time_scaled_limits_slow_a_path_by_the_fraction():
    """Halving the speed of a rest-to-rest time law doubles its duration exactly when v, a
    scale as f, f² (the optimum just stretches in time)."""
    waypoints = smooth_path(12, 6, seed=4)
    full = time_optimal(waypoints, SIX)
    half = time_optimal(waypoints, time_scaled_limits(SIX, 0.5))
    assert half.duration == pytest.approx(2.0 * full.duration, rel=1e-3)


# --- ruckig point to point --------------------------------------------------------------------


@pytest.mark.parametrize("distance", [2.0, 0.1])  # trapezoid (d >= v²/a = 0.5) and triangle
def test_ruckig_single_joint_matches_analytic_time_as_jerk_grows(distance):
    limits = JointLimits([1.0], [2.0], [1e6])
    segment = point_to_point([0.0], [distance], limits)
    assert segment.duration == pytest.approx(rest_to_rest_time(distance, 1.0, 2.0), rel=0.01)
    t, q, qd, qdd = segment.sample(DT)
    assert t[-1] == segment.duration
    assert q[-1, 0] == pytest.approx(distance, abs=1e-9)
    assert qd[-1, 0] == pytest.approx(0.0, abs=1e-9)
    assert_within_limits(qd, qdd, limits)


def test_ruckig_respects_jerk_and_takes_longer_than_jerk_free():
    limits = JointLimits([1.0], [2.0], [10.0])
    segment = point_to_point([0.0], [2.0], limits)
    t, _, _, qdd = segment.sample(1e-4)
    jerk = np.diff(qdd[:, 0]) / np.diff(t)
    assert np.max(np.abs(jerk)) <= 10.0 * (1 + MARGIN)
    # jerk phases of a0/j = 0.2 s around each of the two acceleration ramps: T = d/v + v/a + a/j
    assert segment.duration == pytest.approx(2.0 / 1.0 + 1.0 / 2.0 + 2.0 / 10.0, rel=1e-6)


def test_multi_joint_move_ends_together():
    q0, q1 = np.zeros(6), np.array([2.0, -0.3, 0.8, 0.05, -1.5, 0.6])
    segment = point_to_point(q0, q1, SIX)
    assert np.min(segment.independent_durations) < 0.5 * segment.duration  # the short joints were slowed
    assert segment.duration == pytest.approx(np.max(segment.independent_durations))
    t, q, qd, qdd = segment.sample(DT)
    np.testing.assert_allclose(q[-1], q1, atol=1e-9)
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-9)
    for joint in range(6):
        away = np.abs(q[:, joint] - q1[joint]) > 1e-6 * abs(q1[joint])
        arrival = t[np.flatnonzero(away)[-1] + 1]  # first sample from which the joint stays on target
        assert arrival >= segment.duration - 0.02 * segment.duration, (joint, arrival)
    assert_within_limits(qd, qdd, SIX)


def test_duration_synchronisation_is_exact():
    q0, q1 = np.zeros(6), np.array([1.0, -0.5, 0.3, 0.2, -0.8, 0.6])
    fastest = point_to_point(q0, q1, SIX).duration
    segment = point_to_point(q0, q1, SIX, duration=1.7 * fastest)
    assert segment.duration == pytest.approx(1.7 * fastest, abs=1e-9)
    _, q, qd, qdd = segment.sample(DT)
    np.testing.assert_allclose(q[-1], q1, atol=1e-9)
    assert_within_limits(qd, qdd, SIX)
    with pytest.raises(ValueError, match="at least"):
        point_to_point(q0, q1, SIX, duration=0.5 * fastest)


def test_ruckig_reaches_a_moving_target_state():
    limits = JointLimits([1.0, 1.0], [2.0, 2.0], [20.0, 20.0])
    v1 = np.array([0.4, -0.2])
    segment = point_to_point([0.0, 0.0], [1.0, -0.5], limits, v0=[0.3, 0.0], v1=v1, a0=[0.5, 0.0])
    t, q, qd, qdd = segment.sample(DT)
    np.testing.assert_allclose(q[-1], [1.0, -0.5], atol=1e-9)
    np.testing.assert_allclose(qd[-1], v1, atol=1e-9)
    np.testing.assert_allclose(qd[0], [0.3, 0.0], atol=1e-12)
    np.testing.assert_allclose(qdd[0], [0.5, 0.0], atol=1e-12)
    # velocity is the derivative of position along the sampled trajectory
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=2e-3)


def test_ruckig_brakes_from_an_initial_velocity_above_the_limit():
    limits = JointLimits([1.0], [2.0], [20.0])
    segment = point_to_point([0.0], [2.0], limits, v0=[1.5])
    t, q, qd, _ = segment.sample(DT)
    assert qd[0, 0] == pytest.approx(1.5)
    assert q[-1, 0] == pytest.approx(2.0, abs=1e-9)
    assert np.all(np.abs(qd[t > 0.5, 0]) <= 1.0 * (1 + MARGIN))
    np.testing.assert_allclose(np.gradient(q[:, 0], t)[1:-1], qd[1:-1, 0], atol=2e-3)


@pytest.mark.parametrize("state", [{}, {"v0": [1.5, 0.0, 0.3]}, {"v1": [0.5, 0.2, -0.1], "a0": [1.0, 0.0, 0.0]}, {"duration": 5.0}])
def test_segment_sampling_matches_ruckig_at_time(state):
    import ruckig

    limits = JointLimits([1.0, 1.5, 2.0], [2.0, 3.0, 4.0], [10.0, 20.0, 30.0])
    q0, q1 = [0.0, 0.0, 0.0], [2.0, 0.5, -1.0]
    segment = point_to_point(q0, q1, limits, **state)
    inp = ruckig.InputParameter(3)
    inp.current_position, inp.target_position = q0, q1
    inp.current_velocity = state.get("v0", [0.0] * 3)
    inp.target_velocity = state.get("v1", [0.0] * 3)
    inp.current_acceleration = state.get("a0", [0.0] * 3)
    inp.minimum_duration = state.get("duration")
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits.velocity.tolist(), limits.acceleration.tolist(), limits.jerk.tolist()
    trajectory = ruckig.Trajectory(3)
    ruckig.Ruckig(3).calculate(inp, trajectory)
    assert segment.duration == pytest.approx(trajectory.duration, rel=1e-12)
    times = np.linspace(0.0, trajectory.duration, 101)
    expected = np.array([np.concatenate(trajectory.at_time(t)[:3]) for t in times])
    np.testing.assert_allclose(np.hstack(segment.evaluate(times)), expected, atol=1e-10)


def test_ruckig_invalid_input_is_a_value_error():
    with pytest.raises(ValueError):
        point_to_point([0.0, 0.0], [1.0], SIX)
    with pytest.raises(ValueError):
        point_to_point([0.0] * 6, [1.0] * 6, SIX, synchronization="fast")


def test_ruckig_zero_move():
    segment = point_to_point(np.ones(6), np.ones(6), SIX)
    assert segment.duration == 0.0
    t, q, _, _ = segment.sample(DT)
    assert t.shape == (1,)
    np.testing.assert_allclose(q, np.ones((1, 6)))


# --- TOPP-RA ---------------------------------------------------------------------------------


@pytest.mark.parametrize("distance", [3.0, 0.2])
def test_toppra_straight_line_matches_analytic_time(distance):
    direction = np.array([1.0, -0.5, 0.3, 0.0, 0.8, -0.2])
    direction /= np.linalg.norm(direction)
    waypoints = np.linspace(0.0, distance, 8)[:, None] * direction + 0.1
    speed, accel = line_bounds(direction, SIX)
    expected = rest_to_rest_time(distance, speed, accel)
    timed = time_optimal(waypoints, SIX)
    assert timed.method == "toppra"
    assert timed.duration == pytest.approx(expected, rel=0.02)
    closed_form = time_optimal(waypoints[[0, -1]], SIX)
    assert closed_form.method == "line"
    assert closed_form.duration == pytest.approx(expected, rel=1e-9)
    for path in (timed, closed_form):
        _, q, qd, qdd = path.sample(DT)
        np.testing.assert_allclose(q[[0, -1]], waypoints[[0, -1]], atol=1e-9)
        np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)
        assert_within_limits(qd, qdd, SIX)


def test_toppra_never_exceeds_joint_limits_and_is_tight():
    waypoints = smooth_path(40, 6, seed=1)
    timed = time_optimal(waypoints, SIX)
    _, q, qd, qdd = timed.sample(DT)
    assert_within_limits(qd, qdd, SIX)
    # time-optimal: at every instant some limit is (nearly) active somewhere along the path
    assert np.max(np.abs(qd) / SIX.velocity) > 0.99 or np.max(np.abs(qdd) / SIX.acceleration) > 0.99
    np.testing.assert_allclose(q[0], waypoints[0], atol=1e-9)
    np.testing.assert_allclose(q[-1], waypoints[-1], atol=1e-9)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)
    # the trajectory passes through every waypoint, in order
    at_waypoints, _, _ = timed.evaluate(timed.waypoint_times)
    np.testing.assert_allclose(at_waypoints, waypoints, atol=1e-6)
    assert np.all(np.diff(timed.waypoint_times) > 0)
    np.testing.assert_allclose(timed.gridpoints[[0, -1]], [0.0, np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])


def test_toppra_limits_hold_on_a_rough_path():
    """Random-walk waypoints: a cubic spline with large curvature between grid points."""
    waypoints = np.cumsum(np.random.default_rng(7).normal(0.0, 0.3, (30, 6)), axis=0)
    timed = time_optimal(waypoints, SIX, grid_points=300)
    _, _, qd, qdd = timed.sample(DT)
    assert_within_limits(qd, qdd, SIX)
    assert timed.slowdown >= 1.0


def test_tcp_speed_bound_on_a_linear_tcp_map():
    """TCP = A q: the interpolated TCP is exactly A q(s), so its speed is |A q̇|."""
    rng = np.random.default_rng(3)
    A = rng.normal(0.0, 0.3, (3, 6))
    waypoints = smooth_path(30, 6, seed=2)
    tcp = waypoints @ A.T
    free = time_optimal(waypoints, SIX, tcp=tcp)
    free_speed = np.linalg.norm(free.sample(DT)[2] @ A.T, axis=1)
    bound = 0.3 * float(np.max(free_speed))
    timed = time_optimal(waypoints, SIX, tcp=tcp, tcp_speed=bound)
    t, _, qd, qdd = timed.sample(DT)
    speed = np.linalg.norm(qd @ A.T, axis=1)
    assert np.max(speed) <= bound * (1 + MARGIN)
    assert np.max(speed) >= 0.99 * bound  # the bound is active
    assert timed.duration > free.duration
    assert_within_limits(qd, qdd, SIX)
    _, reported = timed.tcp(t)
    np.testing.assert_allclose(reported, speed, atol=1e-9)


@pytest.mark.parametrize("count", [2, 6])
def test_tcp_speed_bound_on_a_straight_line_matches_analytic_time(count):
    direction = np.array([0.6, 0.0, -0.8, 0.0, 0.0, 0.0])
    length = 2.0
    waypoints = np.linspace(0.0, length, count)[:, None] * direction
    tcp = np.linspace([0.4, 0.0, 0.3], [0.4, 0.5, 0.3], count)  # 0.5 m while the joints move 2 rad
    tcp_speed = 0.1
    speed, accel = line_bounds(direction, SIX)
    speed = min(speed, tcp_speed * length / 0.5)  # ṡ <= v_tcp / |dp/ds|
    expected = rest_to_rest_time(length, speed, accel)
    timed = time_optimal(waypoints, SIX, tcp=tcp, tcp_speed=tcp_speed)
    assert timed.duration == pytest.approx(expected, rel=1e-9 if count == 2 else 0.02)
    _, tcp_speeds = timed.tcp(timed.sample(DT)[0])
    assert np.max(tcp_speeds) <= tcp_speed * (1 + MARGIN)


def test_tcp_speed_bound_for_a_planar_arm():
    """Two-link arm, TCP from forward kinematics at dense waypoints: the real TCP speed
    J(q) q̇ stays within the bound up to the spline's approximation of the FK."""
    links = np.array([0.4, 0.3])
    limits = JointLimits([2.0, 2.0], [5.0, 5.0], [50.0, 50.0])

    def fk(q):
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        return np.stack([links[0] * np.cos(a) + links[1] * np.cos(b), links[0] * np.sin(a) + links[1] * np.sin(b), np.zeros_like(a)], axis=1)

    def tcp_velocity(q, qd):
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        bd = qd[:, 0] + qd[:, 1]
        return np.stack([-links[0] * np.sin(a) * qd[:, 0] - links[1] * np.sin(b) * bd, links[0] * np.cos(a) * qd[:, 0] + links[1] * np.cos(b) * bd], axis=1)

    s = np.linspace(0.0, 1.0, 60)
    waypoints = np.stack([0.2 + 1.2 * s, 1.5 - 1.0 * s**2], axis=1)
    timed = time_optimal(waypoints, limits, tcp=fk(waypoints), tcp_speed=0.25)
    _, q, qd, qdd = timed.sample(DT)
    speed = np.linalg.norm(tcp_velocity(q, qd), axis=1)
    assert np.max(speed) <= 0.25 * 1.01
    assert np.max(speed) >= 0.24
    assert_within_limits(qd, qdd, limits)


def test_ruckig_is_no_faster_than_toppra_on_a_straight_line():
    q0, q1 = np.zeros(6), np.array([1.2, -0.6, 0.4, 0.9, -0.3, 0.5])
    line = np.linspace(q0, q1, 5)
    toppra_time = time_optimal(line, SIX).duration
    phase = point_to_point(q0, q1, SIX, synchronization="phase")
    assert phase.duration >= toppra_time * (1 - 0.02)
    _, q, _, _ = phase.sample(DT)
    offsets = q - q0 - np.outer((q - q0) @ (q1 - q0) / np.dot(q1 - q0, q1 - q0), q1 - q0)
    assert np.max(np.abs(offsets)) < 1e-6  # phase synchronisation stays on the line
    single = JointLimits([1.0], [2.0], [20.0])
    ruckig_time = point_to_point([0.0], [1.5], single).duration
    toppra_single = time_optimal(np.array([[0.0], [0.5], [1.0], [1.5]]), single).duration
    assert ruckig_time >= toppra_single * (1 - 0.02)
    assert toppra_single == pytest.approx(rest_to_rest_time(1.5, 1.0, 2.0), rel=0.02)


def test_boundary_velocities_along_the_path():
    direction = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0]) / np.sqrt(2.0)
    waypoints = np.linspace(0.0, 2.0, 5)[:, None] * direction
    v0 = 1.0 * direction
    timed = time_optimal(waypoints, SIX, start_velocity=v0, end_velocity=0.5)
    _, _, qd, _ = timed.sample(DT)
    np.testing.assert_allclose(qd[0], v0, atol=1e-6)
    np.testing.assert_allclose(qd[-1], 0.5 * direction, atol=1e-6)
    speed, accel = line_bounds(direction, SIX)
    # trapezoid from 1.0 up to the path limit and down to 0.5
    expected = (speed - 1.0) / accel + (speed - 0.5) / accel + (2.0 - (speed**2 - 1.0) / (2 * accel) - (speed**2 - 0.25) / (2 * accel)) / speed
    assert timed.duration == pytest.approx(expected, rel=0.02)
    line = time_optimal(waypoints[[0, -1]], SIX, start_velocity=v0, end_velocity=0.5)
    assert line.duration == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ValueError, match="not along"):
        time_optimal(waypoints, SIX, start_velocity=np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))


def test_boundary_velocity_on_a_curved_path_keeps_the_limits():
    waypoints = smooth_path(20, 6, seed=5)
    tangent = waypoints[1] - waypoints[0]
    timed = time_optimal(waypoints, SIX, start_velocity=0.5)
    _, _, qd, qdd = timed.sample(DT)
    assert np.linalg.norm(qd[0]) == pytest.approx(0.5, rel=1e-6)
    assert np.dot(qd[0], tangent) > 0
    assert_within_limits(qd, qdd, SIX)


def test_infeasible_timing_is_reported():
    waypoints = smooth_path(10, 6, seed=6)
    with pytest.raises(TimingError, match="TOPP-RA"):
        time_optimal(waypoints, SIX, start_velocity=50.0)
    with pytest.raises(TimingError):
        time_optimal(np.array([[0.0] * 6, [0.1] + [0.0] * 5]), SIX, start_velocity=1.9, end_velocity=0.0)


# --- degenerate inputs -----------------------------------------------------------------------


def test_single_waypoint_and_repeated_waypoints_take_no_time():
    for waypoints in (np.full((1, 6), 0.3), np.full((5, 6), 0.3)):
        timed = time_optimal(waypoints, SIX, tcp=np.zeros((waypoints.shape[0], 3)), tcp_speed=0.1)
        assert timed.duration == 0.0
        assert timed.method == "stationary"
        t, q, qd, _ = timed.sample(DT)
        assert t.shape == (1,)
        np.testing.assert_allclose(q, waypoints[:1])
        np.testing.assert_allclose(qd, 0.0)
    with pytest.raises(ValueError):
        time_optimal(np.full((3, 6), 0.3), SIX, start_velocity=np.ones(6))


def test_two_waypoints_and_duplicates_inside_a_path():
    q0, q1 = np.zeros(6), np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    line = time_optimal(np.stack([q0, q0, q1, q1]), SIX)
    assert line.method == "line"
    assert line.duration == pytest.approx(rest_to_rest_time(0.5, 2.0, 4.0), rel=1e-12)
    waypoints = smooth_path(10, 6, seed=8)
    repeated = np.insert(waypoints, [3, 3, 7], waypoints[[2, 2, 6]], axis=0)
    assert time_optimal(repeated, SIX).duration == pytest.approx(time_optimal(waypoints, SIX).duration, rel=1e-9)


def test_bad_inputs_are_value_errors():
    with pytest.raises(ValueError):
        time_optimal(np.zeros((3, 5)), SIX)
    with pytest.raises(ValueError):
        time_optimal(np.zeros((3, 6)), SIX, tcp_speed=0.1)
    with pytest.raises(ValueError):
        time_optimal(np.zeros((3, 6)), SIX, tcp=np.zeros((2, 3)))
    with pytest.raises(ValueError):
        time_optimal(np.array([[np.nan] * 6, [0.0] * 6]), SIX)
    with pytest.raises(ValueError):
        time_optimal(np.zeros((3, 6)), SIX).sample(0.0)


def test_import_does_not_load_toppra_or_matplotlib():
    code = "import sys, demo2prog.timing; print('matplotlib' in sys.modules, 'toppra' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
