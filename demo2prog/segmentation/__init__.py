"""Segmentation: Features -> Segments (docs/segmentation.md).

- options.py: object geometry, the table, SegmentationOptions;
- episodes.py: the grasp signal with perception's flicker bridged (robust episodes);
- fsm.py: the hand-action state machine (Idle, Grasp, Move, Hold, Release);
- pick_place.py: a grasp episode's PickAndPlace parameters;
- actions.py: two-handed carries, the learned segmenter's motions folded in, ids;
- hands.py: `segment`, a hand demonstration's segments;
- observed.py: what a demonstration showed, for a compile that recognised nothing;
- learned.py, training.py: the learned action segmenter; kinesthetic.py: a robot led by hand.
"""

from demo2prog.segmentation.actions import join_bimanual, merge_motions
from demo2prog.segmentation.fsm import GRASP, HOLD, IDLE, MOVE, RELEASE, STATES, hand_states
from demo2prog.segmentation.hands import segment
from demo2prog.segmentation.options import ObjectGeometry, SegmentationOptions, TableTop
from demo2prog.segmentation.pick_place import rest_on_table

__all__ = [
    "GRASP", "HOLD", "IDLE", "MOVE", "RELEASE", "STATES", "ObjectGeometry", "SegmentationOptions", "TableTop",
    "hand_states", "join_bimanual", "merge_motions", "rest_on_table", "segment",
]  # fmt: skip
