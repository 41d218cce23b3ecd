"""Joint acceleration and jerk limits: the cell's, else the shipped model's estimate
(dynamics.yaml), else a conservative default."""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

DEFAULT_ACCELERATION = math.radians(300.0)  # rad/s², for user URDFs without cell values
DEFAULT_JERK = math.radians(3000.0)


@lru_cache(maxsize=None)
def _shipped() -> dict:
    return yaml.safe_load((Path(__file__).resolve().parent / "dynamics.yaml").read_text())


def joint_dynamics(model: str, dof: int, acceleration: tuple[float, ...] | None, jerk: tuple[float, ...] | None) -> tuple[np.ndarray, np.ndarray]:
    """(acceleration, jerk) per joint, rad/s² and rad/s³. Cell values (one, or one per
    joint) win over the model's."""
    shipped = _shipped().get(model, {})

    def pick(cell: tuple[float, ...] | None, key: str, default: float) -> np.ndarray:
        if cell:
            values = np.array(cell, dtype=float)
        elif key in shipped:
            values = np.radians(np.array(shipped[key], dtype=float))
        else:
            values = np.array([default])
        if len(values) == 1:
            values = np.repeat(values, dof)
        if len(values) != dof:
            raise ValueError(f"{len(values)} values for a robot with {dof} joints")
        return values

    return pick(acceleration, "acceleration_deg", DEFAULT_ACCELERATION), pick(jerk, "jerk_deg", DEFAULT_JERK)


def robot_dynamics(robot, dof: int, cell_path: str) -> tuple[np.ndarray, np.ndarray]:
    """joint_dynamics for a cell's robot; cell values for another arm are a diagnostic at
    the robot's limits."""
    from demo2prog.diagnostics import DemoError, Location

    try:
        return joint_dynamics(robot.model, dof, robot.limits.joint_acceleration, robot.limits.joint_jerk)
    except ValueError as error:
        raise DemoError(
            cell_path, f"robot '{robot.id}': joint_acceleration_deg and joint_jerk_deg take one value or one per joint ({error})", Location(line=robot.limits.line)
        ) from None
