"""Segments of a hand demonstration: per hand the state machine's grasp episodes as
PickAndPlace actions, the learned segmenter's motions, then the actions of both hands."""

from __future__ import annotations

from demo2prog.ir.features import Features
from demo2prog.ir.segments import CompositeAction, Segments
from demo2prog.segmentation.actions import join_bimanual, merge_motions, number_segments
from demo2prog.segmentation.episodes import steady_grasp
from demo2prog.segmentation.fsm import grasp_episodes, hand_states, primitives_of
from demo2prog.segmentation.options import ObjectGeometry, SegmentationOptions, TableTop
from demo2prog.segmentation.pick_place import pick_and_place, rest_on_table


def segment(
    features: Features,
    geometry: dict[str, ObjectGeometry],
    options: SegmentationOptions | None = None,
    segmenter=None,
    object_kinds: dict[str, str] | None = None,
    table: TableTop | None = None,
) -> Segments:
    """FSM grasp episodes and, with a learned `segmenter`, the motions it finds (merged).
    Objects picked from or put down on no tracked object rest on the `table` if it is
    just under them."""
    options = options or SegmentationOptions()
    result = Segments(source=features.source, start_ns=features.start_ns, velocity_threshold=options.velocity_threshold)
    for hand in sorted(features.hands, key=lambda h: h.side):
        if len(hand.t_ns) == 0:  # every frame under the confidence threshold
            continue
        hand = steady_grasp(hand, features, geometry, options)
        states = hand_states(hand, options, features.holding(hand))
        primitives = primitives_of(hand, states, features)
        hand_actions: list[CompositeAction] = []
        for first, last in grasp_episodes(states):
            duration = (hand.t_ns[last] - hand.t_ns[first]) / 1e9
            if duration < options.min_episode:
                result.warnings.append(
                    f"{hand.side} hand: ignored a {duration:.2f}s grasp at t={(hand.t_ns[first] - features.start_ns) / 1e9:.2f}s (too short)"
                )
                continue
            action = pick_and_place(hand, states, first, last, features, geometry, options, primitives)
            if action is None:
                result.warnings.append(
                    f"{hand.side} hand: grasp at t={(hand.t_ns[first] - features.start_ns) / 1e9:.2f}s with no object near the fingers"
                )
                continue
            hand_actions.append(action)
        if segmenter is not None:
            intervals = segmenter.intervals(hand, features, object_kinds or {})
            hand_actions = merge_motions(hand_actions, intervals, hand, features, options)
        result.actions += hand_actions
        result.primitives += primitives
    result.actions = join_bimanual(result.actions, options)
    rest_on_table(result.actions, geometry, table, options)
    number_segments(result)
    return result
