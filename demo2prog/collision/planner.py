"""Collision-free joint paths: OMPL's RRT-Connect over the shared collision model, then
shortcut and smoothed.

OMPL (the Open Motion Planning Library, `ompl` on PyPI) plans in the arm's joint space
bounded by its limits, with the caller's validity test (the collision world at the
moment of the motion) checked every JOINT_STEP along each edge, as the validator
samples a joint move. Its path is then shortened (OMPL's shortcutting and vertex
reduction) and thinned to the via points the controller has to pass: every via point
whose neighbours see each other along a valid straight line is dropped. The corners
left are rounded by the controller, blending through the via points (the zone the
caller gives them stays inside the clearance the planner kept).

OMPL draws its random numbers from one process-wide generator whose seed can be set
only before the first draw. To give the same path for the same inputs in every process
(a compile, a build worker that has planned before), each query runs in a forked child
that seeds the generator afresh; the child sees the parent's collision world as it is
at the fork and sends the path back through a pipe.
"""

from __future__ import annotations

import math
import os
import pickle
import select
import signal
from dataclasses import dataclass
from typing import Callable

import numpy as np

from demo2prog.paths import step_count

JOINT_STEP = math.radians(1.0)  # rad between the states checked along an edge (the validator's joint step)
TIME_LIMIT = 10.0  # s a query may take before it is given up
SEED = 20241  # OMPL's random seed in every query
SIMPLIFY_ROUNDS = 4
Validity = Callable[[np.ndarray], bool]


class PlanningUnavailable(RuntimeError):
    """The planner cannot run here (OMPL missing, no fork)."""


@dataclass(frozen=True)
class PlannedPath:
    waypoints: np.ndarray  # (K, J) joint positions from the start to the goal, K >= 2
    states_checked: int


def plan(valid: Validity, start: np.ndarray, goal: np.ndarray, lower: np.ndarray, upper: np.ndarray, time_limit: float = TIME_LIMIT) -> PlannedPath | None:
    """A collision-free joint path from `start` to `goal` (both valid), or None when OMPL
    finds none within `time_limit` seconds."""
    if not hasattr(os, "fork"):
        raise PlanningUnavailable("motion planning needs os.fork (POSIX)")
    _check_ompl()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: plan, send, leave without running the parent's exit handlers
        status = 0
        try:
            os.close(read)
            result = _plan_here(valid, np.asarray(start, float), np.asarray(goal, float), np.asarray(lower, float), np.asarray(upper, float), time_limit)
            _send(write, ("path", result))
        except BaseException:  # noqa: BLE001 - handed to the parent, which raises it
            import traceback

            status = 1
            _send(write, ("error", traceback.format_exc()))
        finally:
            os._exit(status)
    os.close(write)
    try:
        payload = _receive(read, time_limit + 30.0)
    finally:
        os.close(read)
        _reap(pid)
    if payload is None:
        return None  # no answer in time: no path
    kind, value = pickle.loads(payload)
    if kind == "error":
        raise RuntimeError(f"the motion planner failed:\n{value}")
    return value


def _check_ompl() -> None:
    try:
        import ompl  # noqa: F401
    except ImportError:
        raise PlanningUnavailable("the motion planner needs OMPL: pip install ompl==2.0.1") from None


def _send(fd: int, result: tuple[str, object]) -> None:
    data = pickle.dumps(result)
    view = memoryview(len(data).to_bytes(8, "little") + data)
    while view:
        view = view[os.write(fd, view) :]
    os.close(fd)


def _receive(fd: int, timeout: float) -> bytes | None:
    chunks, expected, received = [], None, 0
    while expected is None or received < expected + 8:
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            return None
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            return None  # the child died without answering
        chunks.append(chunk)
        received += len(chunk)
        if expected is None and received >= 8:
            expected = int.from_bytes(b"".join(chunks)[:8], "little")
    return b"".join(chunks)[8:]


def _reap(pid: int) -> None:
    done, _ = os.waitpid(pid, os.WNOHANG)
    if done == 0:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


# ------------------------------------------------------------------- in the child


def _plan_here(valid: Validity, start: np.ndarray, goal: np.ndarray, lower: np.ndarray, upper: np.ndarray, time_limit: float) -> PlannedPath | None:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(SEED)
    dof = len(start)
    checked = [0]

    def is_valid(state) -> bool:
        checked[0] += 1
        return bool(valid(np.array([state[i] for i in range(dof)])))

    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    low, high = _bounds(start, goal, lower, upper)
    for i in range(dof):
        bounds.setLow(i, float(low[i]))
        bounds.setHigh(i, float(high[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(is_valid)
    information = setup.getSpaceInformation()
    information.setStateValidityCheckingResolution(JOINT_STEP / space.getMaximumExtent())
    setup.setStartAndGoalStates(_state(space, start), _state(space, goal))
    setup.setPlanner(og.RRTConnect(information))
    solved = setup.solve(ob.timedPlannerTerminationCondition(time_limit))
    if not setup.haveExactSolutionPath() or not solved:
        return None
    path = setup.getSolutionPath()
    simplifier = og.PathSimplifier(information)
    for _ in range(SIMPLIFY_ROUNDS):
        simplifier.reduceVertices(path)
        simplifier.partialShortcutPath(path)
    waypoints = np.array([[path.getState(k)[i] for i in range(dof)] for k in range(path.getStateCount())])
    waypoints = _thin(waypoints, lambda a, b: _edge_valid(valid, a, b))
    waypoints[0], waypoints[-1] = start, goal
    return PlannedPath(np.round(waypoints, 6), checked[0])


def _bounds(start: np.ndarray, goal: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits, narrowed to half a turn around the start and the goal: a detour
    does not unwind a joint by whole turns."""
    low = np.maximum(lower, np.minimum(start, goal) - math.pi)
    high = np.minimum(upper, np.maximum(start, goal) + math.pi)
    return low, high


def _state(space, values: np.ndarray):
    state = space.allocState()
    for i, value in enumerate(values):
        state[i] = float(value)
    return state


def _edge_valid(valid: Validity, a: np.ndarray, b: np.ndarray) -> bool:
    steps = step_count(float(np.abs(b - a).max()), JOINT_STEP)
    return all(valid(a + (b - a) * k / steps) for k in range(1, steps))


def _thin(waypoints: np.ndarray, connects: Callable[[np.ndarray, np.ndarray], bool]) -> np.ndarray:
    """Drop every via point whose predecessor (kept) and successor connect directly."""
    kept = [waypoints[0]]
    k = 1
    while k < len(waypoints) - 1:
        if connects(kept[-1], waypoints[k + 1]):
            k += 1
            continue
        kept.append(waypoints[k])
        k += 1
    kept.append(waypoints[-1])
    return np.array(kept)
