"""Which hand a track is, from the geometry of its landmarks.

The grasp model sees every hand as a right hand: a left hand's landmarks are mirrored
first (grasp_model.normalise). A track labelled with the wrong side is mirrored when it
should not be, and the network, which never saw a mirrored hand, reads NoGrasp. The
label can be checked: a hand is chiral. The normal n = (index MCP - wrist) x (pinky MCP -
wrist) of the palm points out of the palm of a right hand and out of the back of a left
one, and the fingers and the thumb curl towards the palm: their joints past the knuckles
lie on the palm's side of the plane through the wrist and the two MCPs. Their mean signed
distance from that plane along n, in palm lengths, is positive for a right hand and
negative for a left one, by as much as the hand is bent: about 0.1 for the open hand of
the hand model, 0.3-0.5 for its grasps; a flat hand shows no side.

A track whose frames show the other side clearly (beyond `CLEAR`) in most of its frames
is read as the other hand; one whose clear frames lean to the other side, but in fewer
than that, keeps its label. Either way the compile warns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2prog import handmodel
from demo2prog.ir.recording import HandTrack

CLEAR = 0.05  # palm lengths from the palm's plane: a frame that shows its side
MOST = 0.5  # of a track's frames that must show the other side for it to be read so
CURLING = tuple(j for finger in handmodel.FINGERS.values() for j in finger[1:]) + handmodel.THUMB[1:]
OTHER = {"left": "right", "right": "left"}


@dataclass(frozen=True)
class SideCheck:
    side: str  # the side the landmarks show, or the label where they do not show it clearly
    label: str  # the side the track was labelled
    showing_other: int  # frames that clearly show the other side
    showing_label: int  # frames that clearly show the labelled side
    frames: int  # frames looked at

    @property
    def corrected(self) -> bool:
        return self.side != self.label

    @property
    def doubtful(self) -> bool:
        """The clear frames lean to the other side, too few of them to relabel the track."""
        return not self.corrected and self.showing_other > self.showing_label


def chirality(landmarks: np.ndarray) -> np.ndarray:
    """(N,) for landmarks (N, 21, 3): > 0 where they show a right hand, < 0 a left one (palm lengths)."""
    wrist = landmarks[:, handmodel.WRIST]
    normal = np.cross(landmarks[:, handmodel.INDEX_MCP] - wrist, landmarks[:, handmodel.PINKY_MCP] - wrist)
    length = np.linalg.norm(normal, axis=1)
    usable = length > 1e-12
    unit = np.zeros_like(normal)
    unit[usable] = normal[usable] / length[usable, None]
    offsets = np.einsum("nkj,nj->nk", landmarks[:, list(CURLING)] - wrist[:, None], unit).mean(axis=1)
    return offsets / np.maximum(handmodel.palm_length(landmarks), 1e-12)


def check_side(track: HandTrack, frames: np.ndarray) -> SideCheck:
    """The side of `track` its landmarks show in the rows `frames` (bool, N) selects."""
    label = track.side
    if label not in OTHER:
        return SideCheck(label, label, 0, 0, 0)
    score = chirality(track.landmarks[frames]) * (1.0 if label == "right" else -1.0)  # > 0: as labelled
    other, same = int((score <= -CLEAR).sum()), int((score >= CLEAR).sum())
    relabel = other > same and other >= MOST * len(score)
    return SideCheck(OTHER[label] if relabel else label, label, other, same, int(len(score)))


def side_warning(check: SideCheck, topic: str, span_s: tuple[float, float], kept_for: str | None = None) -> str | None:
    """What the compile says of a check (None: the landmarks agree with the label).
    `kept_for`: the track was corrected but kept its label, because of this reason."""
    if not (check.corrected or check.doubtful):
        return None
    other = OTHER[check.label]
    told = (
        f"{topic}: the hand labelled {check.label} at {span_s[0]:.2f}-{span_s[1]:.2f} s has a {other} hand's geometry "
        f"(its fingers curl to the side a {other} palm faces) in {check.showing_other} of its {check.frames} frames"
    )
    if check.doubtful:
        return f"{told}, a {check.label} hand's in {check.showing_label}: too few to be sure, kept as the {check.label} hand"
    if kept_for is not None:
        return f"{told}: its grasps are read as a {other} hand's; it keeps its label ({kept_for})"
    return f"{told}: read as the {other} hand"
