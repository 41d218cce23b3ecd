"""A generated demonstration as the frontend would read it, without writing an MCAP file.

Training the models takes many sessions; going through the MCAP writer and reader for
each would only add time. The values are rounded as the writer rounds them.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from demo2prog.ir.recording import HandTrack, Label, ObjectTrack, Recording
from demo2prog.synth.generator import Demonstration


def as_recording(demo: Demonstration, name: str = "generated") -> Recording:
    hands = [
        HandTrack(h.side, h.t_ns[h.visible], h.landmarks[h.visible].round(4), h.score[h.visible].round(3))
        for h in demo.hands
    ]
    classes = {o.id: o.owl_class for o in demo.scenario.objects}
    rows: dict[str, list] = defaultdict(list)
    for event in demo.object_events:
        rounded = event.pose.rounded(5)
        rows[event.object_id].append((event.t_ns, rounded.position, rounded.orientation))
    objects = [
        ObjectTrack(object_id, classes[object_id], [r[0] for r in items], [r[1] for r in items], [r[2] for r in items])
        for object_id, items in sorted(rows.items())
    ]
    labels = [Label(l.start_ns, l.end_ns, l.label, l.hand, l.level) for l in demo.labels]
    start = int(min(h.t_ns[0] for h in demo.hands))
    return Recording(
        source=name,
        world_frame="world",
        task=demo.scenario.task,
        start_ns=start,
        end_ns=int(demo.end_ns),
        hands=hands,
        objects=objects,
        labels=sorted(labels, key=lambda l: (l.start_ns, l.level, l.label)),
    )


def frame_labels(recording: Recording, hand: str, t_ns: np.ndarray, mapping: dict[str, str], default: str) -> np.ndarray:
    """Per-frame ground truth: the mapped label of the action covering each stamp."""
    out = np.array([default] * len(t_ns), dtype=object)
    for label in recording.labels:
        if label.level == "action" and label.hand == hand and label.label in mapping:
            out[(t_ns >= label.start_ns) & (t_ns <= label.end_ns)] = mapping[label.label]
    return out
