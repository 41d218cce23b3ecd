"""Robot models: the URDFs that ship with demo2prog, or any user URDF, through pinocchio.

Shipped: ur5e.urdf (Universal Robots' DH parameters) and irb120.urdf (ABB's product
specification), both with simple collision cylinders. A cell names one with `model:` or
points `urdf:` at its own file. The flange frame is `tool0`; TCPs are relative to it.
Inverse kinematics for programs (every solution, configurations, ABB confdata, paths in
one configuration, linear moves) is in `demo2prog.robots.ik`; see docs/robots.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from demo2prog.ir.geometry import Pose

ROBOTS_DIR = Path(__file__).resolve().parent
FLANGE = "tool0"


def shipped_urdf(model: str) -> Path | None:
    path = ROBOTS_DIR / f"{model}.urdf"
    return path if path.is_file() else None


@dataclass
class RobotModel:
    name: str
    model: Any  # pinocchio.Model
    data: Any  # pinocchio.Data
    flange: int  # frame id of tool0
    lower: np.ndarray  # (J,) rad
    upper: np.ndarray
    velocity: np.ndarray  # (J,) rad/s
    joint_names: list[str]

    @staticmethod
    def load(urdf: Path) -> "RobotModel":
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(urdf))
        if not model.existFrame(FLANGE):
            raise ValueError(f"{urdf}: the URDF has no '{FLANGE}' frame (the flange)")
        return RobotModel(
            name=model.name,
            model=model,
            data=model.createData(),
            flange=model.getFrameId(FLANGE),
            lower=np.array(model.lowerPositionLimit),
            upper=np.array(model.upperPositionLimit),
            velocity=np.array(model.velocityLimit),
            joint_names=[n for n in model.names[1:]],
        )

    @property
    def dof(self) -> int:
        return int(self.model.nq)

    def flange_pose(self, q: np.ndarray) -> Pose:
        """The flange in the robot base frame."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        placement = self.data.oMf[self.flange]
        matrix = np.eye(4)
        matrix[:3, :3] = placement.rotation
        matrix[:3, 3] = placement.translation
        return Pose.from_matrix(matrix)

    def flange_poses(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) flange transforms for joint rows (N, J)."""
        return np.stack([self.flange_pose(row).matrix() for row in np.atleast_2d(q)])

    def inverse(self, target: Pose, seed: np.ndarray, iterations: int = 200, tolerance: float = 1e-6) -> np.ndarray | None:
        """Joint positions placing the flange at `target` (base frame), from `seed`; damped
        least squares within the joint limits. None when it does not converge."""
        import pinocchio as pin

        goal = pin.SE3(target.matrix()[:3, :3], target.p)
        q = np.clip(np.asarray(seed, dtype=float), self.lower, self.upper)
        for _ in range(iterations):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.flange]
            error = pin.log6(current.actInv(goal)).vector
            if np.linalg.norm(error) < tolerance:
                return q
            jacobian = pin.computeFrameJacobian(self.model, self.data, q, self.flange, pin.ReferenceFrame.LOCAL)
            damping = 1e-4
            step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping * np.eye(6), error)
            q = np.clip(q + step, self.lower, self.upper)
        return None


@lru_cache(maxsize=None)
def load_robot(urdf: str) -> RobotModel:
    return RobotModel.load(Path(urdf))
