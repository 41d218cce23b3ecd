"""Timing: time-optimal parametrisation of joint paths and jerk-limited point-to-point moves.

The robot program stage turns geometric paths (joint waypoints, optionally with the TCP
position at each) into timed trajectories:

* `time_optimal` — TOPP-RA (toppra) along a cubic spline through the waypoints, parametrised
  by cumulative joint-space distance, under joint velocity and acceleration limits and an
  optional TCP speed bound. Jerk is not limited (TOPP-RA is second order).
* `point_to_point` — a jerk-limited move from one joint state to another with ruckig (one
  segment, computed offline), time-optimal or synchronised to a given duration.

toppra imports matplotlib when it is imported, so it is imported inside the functions that
use it; `import demo2prog.timing` pulls in numpy only. See docs/timing.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "JointLimits",
    "Segment",
    "TimedPath",
    "TimingError",
    "point_to_point",
    "scaled_limits",
    "time_optimal",
    "time_scaled_limits",
]

DISTINCT_TOLERANCE = 1e-9  # rad: consecutive waypoints closer than this are one waypoint
LIMIT_TOLERANCE = 1e-6  # relative overshoot of a limit accepted from the TOPP-RA solution
CHECK_SUBSAMPLES = 8  # points per grid interval at which limits are verified


class TimingError(RuntimeError):
    """A trajectory could not be timed (solver failure or infeasible boundary conditions)."""


# ---------------------------------------------------------------------------------------
# Limits


@dataclass(frozen=True)
class JointLimits:
    """Symmetric per-joint limits: velocity (rad/s), acceleration (rad/s²), jerk (rad/s³)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self) -> None:
        arrays = {name: np.atleast_1d(np.asarray(getattr(self, name), dtype=float)) for name in ("velocity", "acceleration", "jerk")}
        shapes = {a.shape for a in arrays.values()}
        if len(shapes) != 1 or arrays["velocity"].ndim != 1:
            raise ValueError(f"joint limits must be three (J,) arrays of one length, got shapes {[a.shape for a in arrays.values()]}")
        for name, value in arrays.items():
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f"joint {name} limits must be finite and positive, got {value}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def dof(self) -> int:
        return int(self.velocity.shape[0])

    @staticmethod
    def from_robot(robot: Any, acceleration: np.ndarray | float, jerk: np.ndarray | float) -> JointLimits:
        """Velocity limits from a robot model (`demo2prog.robots.RobotModel.velocity`, the
        URDF's `<limit velocity=...>`); accelerations and jerks from the cell, per joint or one
        value for all."""
        velocity = np.asarray(robot.velocity, dtype=float)
        return JointLimits(velocity, np.broadcast_to(acceleration, velocity.shape).copy(), np.broadcast_to(jerk, velocity.shape).copy())


def _fraction(value: float, name: str) -> float:
    if not (0.0 < value <= 1.0):
        raise ValueError(f"{name} must be in (0, 1], got {value}")
    return float(value)


def scaled_limits(limits: JointLimits, velocity_fraction: float, acceleration_fraction: float, jerk_fraction: float | None = None) -> JointLimits:
    """Limits reduced to fractions of the maximum (a controller's programmed speed override).
    The jerk fraction defaults to the acceleration fraction."""
    jerk = acceleration_fraction if jerk_fraction is None else jerk_fraction
    return JointLimits(
        limits.velocity * _fraction(velocity_fraction, "velocity_fraction"),
        limits.acceleration * _fraction(acceleration_fraction, "acceleration_fraction"),
        limits.jerk * _fraction(jerk, "jerk_fraction"),
    )


def time_scaled_limits(limits: JointLimits, speed_fraction: float) -> JointLimits:
    """The limits a trajectory slowed down in time by `speed_fraction` respects: velocity ×f,
    acceleration ×f², jerk ×f³ (a speed slider that stretches time)."""
    f = _fraction(speed_fraction, "speed_fraction")
    return scaled_limits(limits, f, f**2, f**3)


# ---------------------------------------------------------------------------------------
# Sampling helpers


def _time_grid(duration: float, dt: float) -> np.ndarray:
    """0, dt, 2dt, ... and exactly `duration` at the end."""
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    if duration <= 0:
        return np.zeros(1)
    t = np.arange(0.0, duration, dt)
    if duration - t[-1] > 1e-9 * dt:
        t = np.append(t, duration)
    else:
        t[-1] = duration
    return t


class _LinePath:
    """q(s) = start + s * direction on [0, length]; the evaluator protocol toppra's paths use."""

    def __init__(self, start: np.ndarray, direction: np.ndarray, length: float) -> None:
        self.start = np.asarray(start, dtype=float)
        self.direction = np.asarray(direction, dtype=float)
        self.path_interval = np.array([0.0, float(length)])

    @property
    def dof(self) -> int:
        return int(self.start.shape[0])

    def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if order == 0:
            return self.start + s[:, None] * self.direction
        if order == 1:
            return np.broadcast_to(self.direction, (s.shape[0], self.dof)).copy()
        return np.zeros((s.shape[0], self.dof))


class _PolylinePath:
    """p(s) piecewise linear through the points: the TCP's speed bound per waypoint interval
    is then exactly the chord's, where a spline would ring at a change of TCP speed limit."""

    def __init__(self, ss: np.ndarray, points: np.ndarray) -> None:
        self.ss = np.asarray(ss, dtype=float)
        self.points = np.asarray(points, dtype=float)
        self.slopes = np.diff(self.points, axis=0) / np.diff(self.ss)[:, None]
        self.path_interval = np.array([self.ss[0], self.ss[-1]])

    @property
    def dof(self) -> int:
        return int(self.points.shape[1])

    def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if order == 0:
            return np.stack([np.interp(s, self.ss, self.points[:, k]) for k in range(self.dof)], axis=1)
        if order == 1:
            right = np.clip(np.searchsorted(self.ss, s, side="right") - 1, 0, len(self.slopes) - 1)
            left = np.clip(np.searchsorted(self.ss, s, side="left") - 1, 0, len(self.slopes) - 1)
            # on a waypoint the steeper of its two intervals: the bound holds on both sides
            steeper = np.linalg.norm(self.slopes[left], axis=1) > np.linalg.norm(self.slopes[right], axis=1)
            return np.where(steeper[:, None], self.slopes[left], self.slopes[right])
        return np.zeros((s.shape[0], self.dof))


class _Steps:
    """A value per waypoint interval of s; on a waypoint the smaller of its two intervals'."""

    def __init__(self, ss: np.ndarray, values: np.ndarray) -> None:
        self.ss, self.values = np.asarray(ss, dtype=float), np.asarray(values, dtype=float)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        last = len(self.values) - 1
        right = np.clip(np.searchsorted(self.ss, s, side="right") - 1, 0, last)
        left = np.clip(np.searchsorted(self.ss, s, side="left") - 1, 0, last)
        return np.minimum(self.values[left], self.values[right])


Evaluator = Callable[..., np.ndarray]  # path(s, order) -> (M, D)


# ---------------------------------------------------------------------------------------
# Time-optimal path parametrisation


@dataclass
class TimedPath:
    """A geometric path q(s) with a time law s(t): path velocity `sd` at the grid points
    `gridpoints` (the path parameter s, cumulative joint distance in rad) and constant path
    acceleration between them (TOPP-RA's model)."""

    duration: float
    gridpoints: np.ndarray  # (M,) path parameter
    sd: np.ndarray  # (M,) ds/dt at the grid points
    times: np.ndarray  # (M,) t at the grid points
    waypoint_s: np.ndarray  # (K,) path parameter of each distinct waypoint
    method: str  # "toppra", "line" (closed form) or "stationary"
    path: Evaluator = field(repr=False)
    tcp_path: Evaluator | None = field(default=None, repr=False)
    slowdown: float = 1.0  # >1 when the dense limit check had to slow the TOPP-RA result

    @staticmethod
    def build(path: Evaluator, gridpoints: np.ndarray, sd: np.ndarray, waypoint_s: np.ndarray, method: str, tcp_path: Evaluator | None = None, slowdown: float = 1.0) -> TimedPath:
        times = _grid_times(gridpoints, sd)
        return TimedPath(float(times[-1]), gridpoints, sd, times, waypoint_s, method, path, tcp_path, slowdown)

    @property
    def sdd(self) -> np.ndarray:
        """(M-1,) constant path acceleration on each grid interval."""
        return _interval_accelerations(self.gridpoints, self.sd)

    @property
    def waypoint_times(self) -> np.ndarray:
        """(K,) time at which the trajectory passes each distinct waypoint."""
        return self.time_at(self.waypoint_s)

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ṡ, s̈) at times `t` (clipped to [0, duration])."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        if self.gridpoints.shape[0] < 2:
            zeros = np.zeros_like(t)
            return np.full_like(t, self.gridpoints[0]), zeros, zeros
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.shape[0] - 2)
        tau = t - self.times[i]
        u = self.sdd[i]
        s = self.gridpoints[i] + self.sd[i] * tau + 0.5 * u * tau**2
        s = np.clip(s, self.gridpoints[i], self.gridpoints[i + 1])
        sd = np.maximum(self.sd[i] + u * tau, 0.0)
        return s, sd, u

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Time at which the path parameter reaches `s`."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), self.gridpoints[0], self.gridpoints[-1])
        if self.gridpoints.shape[0] < 2:
            return np.zeros_like(s)
        i = np.clip(np.searchsorted(self.gridpoints, s, side="right") - 1, 0, self.gridpoints.shape[0] - 2)
        ds = s - self.gridpoints[i]
        v0 = self.sd[i]
        root = np.sqrt(np.maximum(v0**2 + 2.0 * self.sdd[i] * ds, 0.0))
        denominator = v0 + root
        tau = np.divide(2.0 * ds, denominator, out=np.zeros_like(ds), where=denominator > 0)
        return self.times[i] + tau

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions, velocities and accelerations (M, J) at times `t`."""
        s, sd, sdd = self.path_state(t)
        dq, ddq = self.path(s, 1), self.path(s, 2)
        return self.path(s, 0), dq * sd[:, None], ddq * sd[:, None] ** 2 + dq * sdd[:, None]

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, qd, qdd) every `dt` seconds, the last sample at exactly `duration`."""
        t = _time_grid(self.duration, dt)
        return (t, *self.evaluate(t))

    def tcp(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated TCP positions (M, 3) and speeds (M,) at times `t` (needs `tcp`)."""
        if self.tcp_path is None:
            raise ValueError("this path was timed without TCP positions")
        s, sd, _ = self.path_state(t)
        return self.tcp_path(s, 0), np.linalg.norm(self.tcp_path(s, 1), axis=1) * sd


def _interval_accelerations(gridpoints: np.ndarray, sd: np.ndarray) -> np.ndarray:
    return (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * np.diff(gridpoints))


def _grid_times(gridpoints: np.ndarray, sd: np.ndarray) -> np.ndarray:
    if gridpoints.shape[0] < 2:
        return np.zeros(1)
    mean_speed = sd[1:] + sd[:-1]
    if np.any(mean_speed <= 0):
        raise TimingError("the time law stops inside the path (zero path velocity on a grid interval)")
    return np.concatenate([[0.0], np.cumsum(2.0 * np.diff(gridpoints) / mean_speed)])


def _distinct_mask(waypoints: np.ndarray) -> np.ndarray:
    """Waypoints that do not repeat the previous one."""
    step = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    return np.concatenate([[True], step > DISTINCT_TOLERANCE])


def _distinct(waypoints: np.ndarray, tcp: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Drop waypoints that repeat the previous one (a spline needs increasing s)."""
    step = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    keep = np.concatenate([[True], step > DISTINCT_TOLERANCE])
    return waypoints[keep], None if tcp is None else tcp[keep]


def _grid(ss: np.ndarray, points: int) -> np.ndarray:
    """About `points` grid points, at least two intervals per waypoint interval, with every
    waypoint on the grid; spacing proportional to the interval lengths."""
    lengths = np.diff(ss)
    counts = np.maximum(2, np.ceil(points * lengths / ss[-1])).astype(int)
    segment = np.repeat(np.arange(lengths.shape[0]), counts)
    k = np.arange(segment.shape[0]) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.append(ss[segment] + lengths[segment] * k / counts[segment], ss[-1])


def _path_speed(velocity: np.ndarray | float | None, tangent: np.ndarray, label: str) -> float:
    """ṡ for a boundary velocity: a joint velocity vector along the tangent q'(s), or a
    scalar joint-space speed |q̇| (rad/s)."""
    if velocity is None:
        return 0.0
    v = np.asarray(velocity, dtype=float)
    norm = float(np.linalg.norm(tangent))
    if v.ndim == 0:
        if v < 0:
            raise ValueError(f"{label} speed must be non-negative, got {float(v)}")
        return float(v) / norm
    if v.shape != tangent.shape:
        raise ValueError(f"{label} must be a scalar speed or a ({tangent.shape[0]},) joint velocity, got shape {v.shape}")
    sd = float(v @ tangent) / norm**2
    if np.linalg.norm(v - sd * tangent) > 1e-6 * max(1.0, float(np.linalg.norm(v))) or sd < 0:
        raise ValueError(f"{label} {v} is not along the path direction {tangent / norm} at that end")
    return sd


def _speed_bounds(path: Evaluator, tcp_path: Evaluator | None, s: np.ndarray, limits: JointLimits, tcp_speed: float | None, caps: "_Steps | None" = None) -> np.ndarray:
    """(M, J) per-joint velocity bound combining the joint limit with the TCP speed:
    |q_i'(s)| ṡ <= |q_i'(s)| v_tcp / |p'(s)| is ṡ <= v_tcp / |p'(s)| for any moving joint."""
    dq = np.abs(path(s, 1))
    bound = np.broadcast_to(limits.velocity, dq.shape).copy()
    if tcp_path is not None and tcp_speed is not None:
        dp = np.linalg.norm(tcp_path(s, 1), axis=1)
        ratio = np.divide(tcp_speed, dp, out=np.full_like(dp, np.inf), where=dp > 1e-12)
        bound = np.minimum(bound, dq * ratio[:, None])
    if caps is not None:
        bound = np.minimum(bound, caps(s)[:, None])
    return np.maximum(bound, 1e-9)  # a joint with q_i' = 0 bounds nothing


def _varying_limit(path: Evaluator, tcp_path: Evaluator | None, grid: np.ndarray, limits: JointLimits, tcp_speed: float | None, caps: "_Steps | None" = None) -> Callable[[float], np.ndarray]:
    """toppra's vlim_func(s) -> (J, 2), tabulated on the grid (vectorised) with an exact
    fallback for other s."""
    table = _speed_bounds(path, tcp_path, grid, limits, tcp_speed, caps)

    def vlim(s: float) -> np.ndarray:
        i = int(np.searchsorted(grid, s))
        row = table[i] if i < grid.shape[0] and abs(grid[i] - s) <= 1e-12 * max(1.0, grid[-1]) else _speed_bounds(path, tcp_path, np.array([s]), limits, tcp_speed, caps)[0]
        return np.stack([-row, row], axis=1)

    return vlim


def _limit_ratios(path: Evaluator, tcp_path: Evaluator | None, grid: np.ndarray, sd: np.ndarray, limits: JointLimits, tcp_speed: float | None, caps: "_Steps | None" = None) -> tuple[float, float]:
    """Largest (velocity, acceleration) limit ratio along the time law, checked at
    CHECK_SUBSAMPLES points per interval including both ends (x = ṡ² is linear in s)."""
    if grid.shape[0] < 2:
        return 0.0, 0.0
    u = _interval_accelerations(grid, sd)
    f = np.linspace(0.0, 1.0, CHECK_SUBSAMPLES + 1)
    s = (grid[:-1, None] + np.diff(grid)[:, None] * f).ravel()
    x = (sd[:-1, None] ** 2 + (sd[1:] ** 2 - sd[:-1] ** 2)[:, None] * f).ravel()
    u = np.repeat(u, f.shape[0])
    speed = np.sqrt(np.maximum(x, 0.0))
    dq = path(s, 1)
    joint_limit = limits.velocity if caps is None else np.minimum(limits.velocity, caps(s)[:, None])
    velocity = np.max(np.abs(dq) * speed[:, None] / joint_limit)
    acceleration = np.max(np.abs(path(s, 2) * x[:, None] + dq * u[:, None]) / limits.acceleration)
    if tcp_path is not None and tcp_speed is not None:
        velocity = max(velocity, float(np.max(np.linalg.norm(tcp_path(s, 1), axis=1) * speed)) / tcp_speed)
    return float(velocity), float(acceleration)


def _line_law(length: float, speed: float, acceleration: float, sd0: float, sd1: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form time-optimal law on a straight path: trapezoid or triangle in ṡ."""
    slack = 1e-9 * max(speed, 1.0)
    if sd0 > speed + slack or sd1 > speed + slack:
        raise TimingError(f"boundary path speed ({sd0:.6g}, {sd1:.6g}) above the path speed limit {speed:.6g}")
    if abs(sd0**2 - sd1**2) > 2.0 * acceleration * length * (1 + 1e-9):
        raise TimingError(f"cannot change path speed from {sd0:.6g} to {sd1:.6g} within {length:.6g} at {acceleration:.6g}")
    peak = np.sqrt(min(speed**2, acceleration * length + 0.5 * (sd0**2 + sd1**2)))
    peak = max(peak, sd0, sd1)
    s_accel = np.clip((peak**2 - sd0**2) / (2.0 * acceleration), 0.0, length)
    s_decel = np.clip(length - (peak**2 - sd1**2) / (2.0 * acceleration), s_accel, length)
    eps = 1e-12 * length
    points = [(0.0, sd0)]
    for s, v in ((s_accel, peak), (s_decel, peak)):
        if s - points[-1][0] > eps:
            points.append((s, v))
    if length - points[-1][0] > eps:
        points.append((length, sd1))
    else:
        points[-1] = (length, sd1)
    grid, sd = (np.array(column, dtype=float) for column in zip(*points))
    return grid, sd


def _toppra_law(path: Evaluator, tcp_path: Evaluator | None, grid: np.ndarray, limits: JointLimits, tcp_speed: float | None, sd0: float, sd1: float, caps: "_Steps | None" = None) -> np.ndarray:
    """TOPP-RA path velocities at the grid points; TimingError when toppra fails."""
    from toppra import algorithm, constraint

    if (tcp_path is not None and tcp_speed is not None) or caps is not None:
        velocity = constraint.JointVelocityConstraintVarying(_varying_limit(path, tcp_path, grid, limits, tcp_speed, caps))
    else:
        velocity = constraint.JointVelocityConstraint(np.array(limits.velocity))
    acceleration = constraint.JointAccelerationConstraint(np.array(limits.acceleration))
    try:
        instance = algorithm.TOPPRA([velocity, acceleration], path, gridpoints=grid, solver_wrapper="seidel")
        instance.compute_parameterization(sd0, sd1)
    except Exception as exc:  # toppra raises assorted errors on bad input
        raise TimingError(f"TOPP-RA raised {type(exc).__name__}: {exc}") from exc
    data = instance.problem_data
    if data.return_code != algorithm.ParameterizationReturnCode.Ok or data.sd_vec is None or not np.all(np.isfinite(data.sd_vec)):
        raise TimingError(
            f"TOPP-RA failed ({data.return_code.value}) on a path of length {grid[-1]:.6g} with {grid.shape[0]} grid points, "
            f"boundary path speeds ({sd0:.6g}, {sd1:.6g})"
        )
    return np.maximum(np.asarray(data.sd_vec, dtype=float), 0.0)


def _validated(waypoints: np.ndarray, limits: JointLimits, tcp: np.ndarray | None, tcp_speed: float | None) -> tuple[np.ndarray, np.ndarray | None]:
    q = np.asarray(waypoints, dtype=float)
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != limits.dof:
        raise ValueError(f"waypoints must be (N, {limits.dof}) with N >= 1, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("waypoints contain non-finite values")
    p = None if tcp is None else np.asarray(tcp, dtype=float)
    if p is not None and (p.shape != (q.shape[0], 3) or not np.all(np.isfinite(p))):
        raise ValueError(f"tcp must be finite ({q.shape[0]}, 3), got shape {p.shape}")
    if tcp_speed is not None:
        if p is None:
            raise ValueError("tcp_speed needs the tcp positions at the waypoints")
        if not tcp_speed > 0:
            raise ValueError(f"tcp_speed must be positive, got {tcp_speed}")
    return q, p


def _spline(ss: np.ndarray, values: np.ndarray) -> Evaluator:
    import toppra

    return toppra.SplineInterpolator(ss, values)


def time_optimal(
    waypoints: np.ndarray,
    limits: JointLimits,
    tcp: np.ndarray | None = None,
    tcp_speed: float | None = None,
    start_velocity: np.ndarray | float | None = None,
    end_velocity: np.ndarray | float | None = None,
    grid_points: int = 1000,
    tcp_polyline: bool = False,
    joint_speed_caps: np.ndarray | None = None,
) -> TimedPath:
    """Time-optimal timing of the joint path through `waypoints` (N, J).

    The path is a not-a-knot cubic spline q(s) through the waypoints with s the cumulative
    joint-space distance (rad); two distinct waypoints give a straight joint line timed in
    closed form. Limits: |q̇_i| <= velocity_i, |q̈_i| <= acceleration_i and, with `tcp`
    (N, 3) and `tcp_speed` (m/s), |ṗ| <= tcp_speed for the TCP spline p(s) through `tcp`,
    or with `tcp_polyline` the polyline through it (for dense waypoints: its chords keep a
    TCP bound that changes from one waypoint interval to the next exact, where a spline
    would ring). `joint_speed_caps` (N-1,) caps every joint's speed per waypoint interval (a
    controller's programmed joint speed for some motions of a chain); with it the path
    needs at least three distinct waypoints.
    Boundary velocities are joint velocity vectors along the path (or scalar joint-space
    speeds); rest-to-rest by default. Raises TimingError when no timing is found.
    """
    q, p = _validated(waypoints, limits, tcp, tcp_speed)
    keep = _distinct_mask(q)
    q, p = q[keep], None if p is None else p[keep]
    if q.shape[0] == 1:
        if _nonzero(start_velocity) or _nonzero(end_velocity):
            raise ValueError("a path with a single distinct waypoint can only be timed at rest")
        zero = np.zeros(1)
        tcp_path = None if p is None else _LinePath(p[0], np.zeros(3), 0.0)
        return TimedPath.build(_LinePath(q[0], np.zeros(limits.dof), 0.0), zero, zero, zero, "stationary", tcp_path)
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    if q.shape[0] == 2:
        if joint_speed_caps is not None:
            cap = float(np.asarray(joint_speed_caps, dtype=float)[keep[1:]].min())
            limits = JointLimits(np.minimum(limits.velocity, cap), limits.acceleration, limits.jerk)
        return _time_line(q, p, ss, limits, tcp_speed, start_velocity, end_velocity)
    path = _spline(ss, q)
    tcp_path = None if p is None else (_PolylinePath(ss, p) if tcp_polyline else _spline(ss, p))
    sd0 = _path_speed(start_velocity, path(np.array([0.0]), 1)[0], "start_velocity")
    sd1 = _path_speed(end_velocity, path(np.array([ss[-1]]), 1)[0], "end_velocity")
    grid = _grid(ss, max(int(grid_points), 2))
    caps = None if joint_speed_caps is None else _Steps(ss, np.asarray(joint_speed_caps, dtype=float)[keep[1:]])
    sd = _toppra_law(path, tcp_path, grid, limits, tcp_speed, sd0, sd1, caps)
    sd, slowdown = _enforce_limits(path, tcp_path, grid, sd, limits, tcp_speed, sd0, sd1, caps)
    return TimedPath.build(path, grid, sd, ss, "toppra", tcp_path, slowdown)


def _nonzero(velocity: np.ndarray | float | None) -> bool:
    return velocity is not None and bool(np.any(np.asarray(velocity, dtype=float) != 0))


def _time_line(q: np.ndarray, p: np.ndarray | None, ss: np.ndarray, limits: JointLimits, tcp_speed: float | None, v0: Any, v1: Any) -> TimedPath:
    length = float(ss[-1])
    direction = (q[1] - q[0]) / length
    path = _LinePath(q[0], direction, length)
    tcp_path = None if p is None else _LinePath(p[0], (p[1] - p[0]) / length, length)
    moving = np.abs(direction) > 0
    speed = float(np.min(limits.velocity[moving] / np.abs(direction[moving])))
    accel = float(np.min(limits.acceleration[moving] / np.abs(direction[moving])))
    if tcp_path is not None and tcp_speed is not None:
        tcp_rate = float(np.linalg.norm(tcp_path.direction))
        speed = speed if tcp_rate <= 1e-12 else min(speed, tcp_speed / tcp_rate)
    grid, sd = _line_law(length, speed, accel, _path_speed(v0, direction, "start_velocity"), _path_speed(v1, direction, "end_velocity"))
    return TimedPath.build(path, grid, sd, ss, "line", tcp_path)


def _enforce_limits(path: Evaluator, tcp_path: Evaluator | None, grid: np.ndarray, sd: np.ndarray, limits: JointLimits, tcp_speed: float | None, sd0: float, sd1: float, caps: "_Steps | None" = None) -> tuple[np.ndarray, float]:
    """TOPP-RA enforces the limits at the grid points; between them the cubic path can
    overshoot. Verify densely and, if needed, slow down: uniformly in time when the law
    starts and ends at rest, otherwise by re-solving with tightened limits (keeping the
    boundary speeds). Returns the path velocities and the slowdown factor applied."""
    rv, ra = _limit_ratios(path, tcp_path, grid, sd, limits, tcp_speed, caps)
    if max(rv, ra) <= 1.0 + LIMIT_TOLERANCE:
        return sd, 1.0
    if sd0 == 0.0 and sd1 == 0.0:
        worst = max(rv, np.sqrt(ra))
        return sd / worst, float(worst)
    scale_v, scale_a = 1.0, 1.0
    for _ in range(4):
        scale_v, scale_a = scale_v * max(rv, 1.0), scale_a * max(ra, 1.0)
        tighter = JointLimits(limits.velocity / scale_v, limits.acceleration / scale_a, limits.jerk)
        tighter_caps = None if caps is None else _Steps(caps.ss, caps.values / scale_v)
        sd = _toppra_law(path, tcp_path, grid, tighter, None if tcp_speed is None else tcp_speed / scale_v, sd0, sd1, tighter_caps)
        rv, ra = _limit_ratios(path, tcp_path, grid, sd, limits, tcp_speed, caps)
        if max(rv, ra) <= 1.0 + LIMIT_TOLERANCE:
            return sd, float(max(scale_v, np.sqrt(scale_a)))
    raise TimingError(f"the TOPP-RA result exceeds the limits (velocity x{rv:.4f}, acceleration x{ra:.4f}) with the boundary speeds requested")


# ---------------------------------------------------------------------------------------
# Jerk-limited point-to-point (ruckig)


@dataclass
class Segment:
    """A jerk-limited joint trajectory from ruckig: per joint, piecewise-constant jerk
    phases (`phase_start` (J, P) times with the state at each phase start)."""

    duration: float
    independent_durations: np.ndarray  # (J,) each joint's own minimum duration
    phase_start: np.ndarray  # (J, P)
    position: np.ndarray  # (J, P) state at each phase start
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions, velocities and accelerations (M, J) at times `t` (clipped)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        dofs = np.arange(self.phase_start.shape[0])[:, None]
        phase = np.maximum(np.array([np.searchsorted(row, t, side="right") - 1 for row in self.phase_start]), 0)
        tau = t[None, :] - self.phase_start[dofs, phase]
        p, v, a, j = (x[dofs, phase] for x in (self.position, self.velocity, self.acceleration, self.jerk))
        q = p + tau * (v + tau * (a / 2.0 + tau * j / 6.0))
        qd = v + tau * (a + tau * j / 2.0)
        qdd = a + tau * j
        return q.T, qd.T, qdd.T

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, qd, qdd) every `dt` seconds, the last sample at exactly `duration`."""
        t = _time_grid(self.duration, dt)
        return (t, *self.evaluate(t))


def _state(value: np.ndarray | None, dof: int, name: str) -> list[float]:
    if value is None:
        return [0.0] * dof
    array = np.asarray(value, dtype=float)
    if array.shape != (dof,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite ({dof},) array, got {array}")
    return array.tolist()


def _phases(trajectory: Any) -> tuple[np.ndarray, ...]:
    """Phase tables (J, 10) of each DoF: two brake phases (zero-length when there is no
    brake), the seven jerk phases, then a hold at the final state."""
    rows = []
    for profile in trajectory.profiles[0]:
        if profile.accel.duration > 0:
            raise TimingError("ruckig returned a post-profile (target state outside the limits), which is not supported")
        brake = profile.brake
        durations = np.concatenate([brake.t if brake.duration > 0 else [0.0, 0.0], profile.t])
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        rows.append([
            starts,
            np.concatenate([brake.p, profile.p]),
            np.concatenate([brake.v, profile.v]),
            np.concatenate([brake.a, profile.a]),
            np.concatenate([brake.j, profile.j, [0.0]]),
        ])
    return tuple(np.array([row[k] for row in rows], dtype=float) for k in range(5))


def point_to_point(
    q0: np.ndarray,
    q1: np.ndarray,
    limits: JointLimits,
    v0: np.ndarray | None = None,
    v1: np.ndarray | None = None,
    a0: np.ndarray | None = None,
    a1: np.ndarray | None = None,
    duration: float | None = None,
    synchronization: str = "time",
) -> Segment:
    """Jerk-limited move from state (q0, v0, a0) to (q1, v1, a1) with ruckig (offline, one
    segment): time-optimal, or lasting exactly `duration` (ValueError if shorter than the
    minimum). All joints finish together; `synchronization="phase"` also keeps the joint
    profiles proportional (a straight joint line) when ruckig can."""
    import ruckig

    dof = limits.dof
    inp = ruckig.InputParameter(dof)
    inp.current_position, inp.target_position = _state(q0, dof, "q0"), _state(q1, dof, "q1")
    inp.current_velocity, inp.target_velocity = _state(v0, dof, "v0"), _state(v1, dof, "v1")
    inp.current_acceleration, inp.target_acceleration = _state(a0, dof, "a0"), _state(a1, dof, "a1")
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits.velocity.tolist(), limits.acceleration.tolist(), limits.jerk.tolist()
    modes = {"time": ruckig.Synchronization.Time, "phase": ruckig.Synchronization.Phase}
    if synchronization not in modes:
        raise ValueError(f"synchronization must be one of {sorted(modes)}, got {synchronization!r}")
    inp.synchronization = modes[synchronization]
    if duration is not None:
        if not (np.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration must be finite and non-negative, got {duration}")
        inp.minimum_duration = float(duration)
    trajectory = ruckig.Trajectory(dof)
    try:
        result = ruckig.Ruckig(dof).calculate(inp, trajectory)
    except (RuntimeError, getattr(ruckig, "RuckigError", RuntimeError)) as exc:  # invalid input (RuckigError is no RuntimeError in 0.19)
        raise ValueError(f"ruckig rejected the move: {str(exc).strip()}") from exc
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TimingError(f"ruckig failed: {result.name}")
    total = float(trajectory.duration)
    if duration is not None and total > duration * (1 + 1e-9) + 1e-12:
        raise ValueError(f"the move cannot take {duration:.6g} s: it needs at least {total:.6g} s (or that duration is not reachable)")
    starts, position, velocity, acceleration, jerk = _phases(trajectory)
    return Segment(total, np.array(trajectory.independent_min_durations, dtype=float), starts, position, velocity, acceleration, jerk)
