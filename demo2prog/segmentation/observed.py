"""What a demonstration showed, in one line: for the diagnostic of a compile that
recognised no action in it (docs/segmentation.md, "When nothing is recognised")."""

from __future__ import annotations

import numpy as np

from demo2prog.ir.features import Features, HandFeatures, TcpTrack
from demo2prog.ir.recording import ObjectTrack
from demo2prog.ir.segments import Segments

NAMED = 3  # moved objects named at most


def observed(features: Features, segments: Segments, moved_distance: float) -> str:
    """The hands (frames, grasp types, how often they closed) or the robot led by hand,
    the objects and whether any moved more than `moved_distance`, and the first thing
    segmentation warned of."""
    if features.tcp is not None:
        parts = [_robot_seen(features.tcp)]
    else:
        parts = [_hand_seen(hand, features) for hand in sorted(features.hands, key=lambda h: h.side)] or ["no hand tracked"]
    parts.append(_objects_seen(features.objects, moved_distance))
    if segments.warnings:
        more = f" (and {len(segments.warnings) - 1} more)" if len(segments.warnings) > 1 else ""
        parts.append(f"{segments.warnings[0]}{more}")
    return "; ".join(parts)


def _hand_seen(hand: HandFeatures, features: Features) -> str:
    kept = len(hand.t_ns)
    seen = f"{hand.side} hand in {kept} of {hand.frames_total} frames"
    if kept == 0:
        return f"{seen} (none above the confidence threshold)"
    counts = np.bincount(hand.grasp, minlength=len(features.grasp_classes))
    order = np.argsort(-counts, kind="stable")
    shares = ", ".join(f"{features.grasp_classes[i]} {_percent(counts[i] / kept)}" for i in order if counts[i])
    return f"{seen} ({shares}), {_times(_closings(features.holding(hand)))}"


def _closings(holding: np.ndarray) -> int:
    """How often the hand took a grasp shape: the runs of holding frames."""
    return int(np.count_nonzero(np.diff(holding.astype(np.int8), prepend=0) == 1))


def _times(closings: int) -> str:
    return "never closed" if closings == 0 else f"closed {closings} time{'s' if closings > 1 else ''}"


def _robot_seen(tcp: TcpTrack) -> str:
    travelled = float(np.linalg.norm(np.diff(tcp.position, axis=0), axis=1).sum()) if len(tcp.t_ns) > 1 else 0.0
    closed = _closings(tcp.closed)
    gripper = "the gripper never closed" if closed == 0 else f"the gripper {_times(closed)} ({_percent(float(tcp.closed.mean()))} of the frames)"
    return f"robot '{tcp.robot}' in {len(tcp.t_ns)} joint-state frames, its TCP travelled {travelled:.2f} m, {gripper}"


def _objects_seen(objects: list[ObjectTrack], moved_distance: float) -> str:
    tracked = [o for o in objects if o.source != "cell"]  # the cell's fixtures are not tracked
    if not tracked:
        return "no object tracked"
    moved = [o.id for o in tracked if np.max(np.linalg.norm(o.position - o.position[0], axis=1)) > moved_distance]
    named = ", ".join(moved[:NAMED]) + (", ..." if len(moved) > NAMED else "")
    which = "none moved" if not moved else f"{len(moved)} moved ({named})"
    return f"{len(tracked)} object{'s' if len(tracked) > 1 else ''} tracked, {which}"


def _percent(share: float) -> str:
    return "<1%" if 0 < share < 0.005 else f"{share:.0%}"
