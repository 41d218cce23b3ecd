"""Training the action segmenter (`demo2prog train segmenter`) on generated sessions.

Sessions are switch-panel sessions with a shuffled script and a jittered layout, and
control-cabinet assemblies (whose pick-and-place actions are "Other" to this model, so
that it learns that a part carried to a rail is not a stage slid along one). Each goes
through the real perception stage (the shipped grasp LSTM, interaction hysteresis), so
the segmenter is trained on the features it will see. Seeded and deterministic.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from demo2prog.evaluation import Segment, edit_score, f1_at
from demo2prog.ir.features import Features
from demo2prog.kb import KnowledgeBase, OntologySource, UnknownName, resolve_ontology
from demo2prog.perception import perceive
from demo2prog.segmentation.learned import (
    DEFAULT_WEIGHTS,
    NOTHING,
    OTHER,
    ActionSegmenter,
    frame_inputs,
    input_width,
    object_kind,
    post_process,
)
from demo2prog.sequence_model import Tagger, Training, build_network, deterministic, fit, on_grid
from demo2prog.synth.generator import generate
from demo2prog.synth.recording import as_recording, frame_labels
from demo2prog.synth.scenarios import control_cabinet
from demo2prog.synth.switch_panel import random_switch_panel

MOTIONS = [OTHER, "Flip", "Push", "Turn", "MoveGrasped"]
# Ground-truth action labels of the generated sessions -> the motion the model should see.
LABEL_TO_MOTION = {"FlipSwitch": "Flip", "PushButton": "Push", "TurnHandle": "Turn", "MoveWhileGrasping": "MoveGrasped"}
OBJECT_KINDS = [NOTHING, "ToggleSwitch", "Button", "Crank", "LinearStage", "Rail", "ControlPanel", "MachineControl", "Part", "Fixture", "HandTool"]
ONTOLOGIES = ("switch_panel", "control_cabinet")


@dataclass(frozen=True)
class SegmenterSpec:
    seed: int = 11
    panel_sessions: int = 36
    assembly_sessions: int = 6
    held_out_sessions: int = 8
    window: int = 30
    windows_per_session: int = 500
    epochs: int = 12
    batch: int = 128
    learning_rate: float = 3e-3
    hidden: int = 64
    layers: int = 2
    threads: int = 2


@dataclass
class _Session:
    features: Features
    hand: object  # HandFeatures of the right hand
    inputs: np.ndarray  # (G, F) on the frame grid
    labels: np.ndarray  # (G,) motion index on the grid (Other where no frame)
    slot: np.ndarray  # grid slot of each kept frame
    recording: object


def kinds_for(features: Features, kb: KnowledgeBase) -> dict[str, str]:
    out = {}
    for track in features.objects:
        try:
            out[track.id] = object_kind(kb.ancestors(track.owl_class), OBJECT_KINDS)
        except UnknownName:
            out[track.id] = NOTHING
    return out


def _session(scenario, seed: int, kb: KnowledgeBase, config: dict) -> _Session:
    recording = as_recording(generate(scenario, seed))
    features = perceive(recording, {o.id: o.size for o in scenario.objects})
    hand = features.hand("right")
    inputs = frame_inputs(hand, features, kinds_for(features, kb), config)
    grid, slot = on_grid(hand.t_ns, inputs)
    truth = frame_labels(recording, "right", hand.t_ns, LABEL_TO_MOTION, OTHER)
    labels = np.zeros(len(grid), dtype=np.int64)
    labels[slot] = [MOTIONS.index(m) for m in truth]
    return _Session(features, hand, grid, labels, slot, recording)


def _sessions(spec: SegmenterSpec, kb: KnowledgeBase, config: dict, offset: int, panels: int, assemblies: int, on_progress) -> list[_Session]:
    out = []
    for i in range(panels):
        rng = np.random.default_rng(spec.seed * 1000 + offset + i)
        out.append(_session(random_switch_panel(rng), spec.seed * 1000 + offset + i, kb, config))
        on_progress()
    for i in range(assemblies):
        out.append(_session(control_cabinet(), spec.seed * 1000 + offset + 500 + i, kb, config))
        on_progress()
    return out


def _windows(sessions: list[_Session], spec: SegmenterSpec, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = [], []
    for session in sessions:
        g = len(session.inputs)
        starts = rng.integers(0, max(g - spec.window, 1), spec.windows_per_session)
        index = starts[:, None] + np.arange(spec.window)[None]
        index = np.minimum(index, g - 1)
        xs.append(session.inputs[index])
        ys.append(session.labels[index])
    return np.concatenate(xs).astype(np.float32), np.concatenate(ys)


def train_segmenter(spec: SegmenterSpec, out: Path = DEFAULT_WEIGHTS, on_progress: Callable[[str], None] | None = None) -> dict:
    training_plan = Training(spec.seed, spec.epochs, spec.batch, spec.learning_rate, spec.threads)
    deterministic(training_plan)
    progress = on_progress or (lambda message: None)
    kb = KnowledgeBase([OntologySource(resolve_ontology(name), "training") for name in ONTOLOGIES])
    from demo2prog.perception.grasp_model import shipped_classifier

    config = {
        "format": "demo2prog/segmenter-lstm@1",
        "classes": MOTIONS,
        "grasp_classes": list(shipped_classifier().classes),
        "object_kinds": OBJECT_KINDS,
        "hidden": spec.hidden,
        "layers": spec.layers,
        "window": spec.window,
    }
    config["inputs"] = input_width(config["grasp_classes"], config["object_kinds"])
    training = _sessions(spec, kb, config, 0, spec.panel_sessions, spec.assembly_sessions, lambda: progress("session"))
    held_out = _sessions(spec, kb, config, 700, spec.held_out_sessions, 2, lambda: progress("session"))
    x, y = _windows(training, spec, np.random.default_rng(spec.seed))

    network = build_network(config["inputs"], len(MOTIONS), spec.hidden, spec.layers)
    fit(network, x, y, training_plan, lambda epoch, loss: progress(f"epoch {epoch + 1}/{spec.epochs}: loss {loss:.4f}"))
    tagger = Tagger(network, config)
    results = _evaluate(ActionSegmenter(tagger), held_out, kb)
    tagger.save(out)
    card = {"model": config, "training": asdict(spec), "held_out": results, "parameters": int(sum(p.numel() for p in network.parameters()))}
    _write_card(card, out)
    return card


def _evaluate(segmenter: ActionSegmenter, sessions: list[_Session], kb: KnowledgeBase) -> dict:
    correct = total = 0
    edits, f1 = [], {10: [], 25: [], 50: []}
    confusion = np.zeros((len(MOTIONS), len(MOTIONS)), dtype=np.int64)
    for session in sessions:
        kinds = kinds_for(session.features, kb)
        predicted = segmenter.frame_motions(session.hand, session.features, kinds)
        truth = session.labels[session.slot]
        correct += int((predicted == truth).sum())
        total += len(truth)
        np.add.at(confusion, (truth, predicted), 1)
        t = (session.hand.t_ns - session.hand.t_ns[0]) / 1e9
        found = [Segment(i.motion, t[i.first], t[i.last]) for i in post_process(predicted, segmenter.motions, "right", segmenter.tagger.window)]
        expected = [Segment(i.motion, t[i.first], t[i.last]) for i in post_process(truth, segmenter.motions, "right", 1)]
        edits.append(edit_score(found, expected))
        for k in f1:
            f1[k].append(f1_at(found, expected, k))
    return {
        "sessions": len(sessions),
        "frame_accuracy": round(correct / max(total, 1), 4),
        "edit": round(float(np.mean(edits)), 2),
        **{f"f1@{k}": round(float(np.mean(v)), 4) for k, v in f1.items()},
        "confusion": confusion.tolist(),
    }


def _write_card(card: dict, weights: Path) -> None:
    weights.with_suffix(".card.json").write_text(json.dumps(card, indent=1) + "\n", encoding="utf-8")
    held = card["held_out"]
    classes = card["model"]["classes"]
    lines = [
        "# Model card: action segmenter",
        "",
        "Tags every frame of a hand with a motion (seed 001's non-prehensile and continuous",
        "actions) from windows that fuse the hand skeleton with the interacted object.",
        "Written by `demo2prog train segmenter`; do not edit.",
        "",
        f"- Motions: {', '.join(classes)}",
        f"- Object kinds: {', '.join(card['model']['object_kinds'])} (an object takes the first among its class's ancestors)",
        f"- Per-frame inputs ({card['model']['inputs']}): normalised skeleton (60), validity, palm velocity and speed, "
        "grasp type (one-hot over the grasp LSTM's classes), object kind (one-hot), distance to the object",
        f"- Network: bidirectional LSTM, {card['model']['layers']} layers of {card['model']['hidden']} units; "
        f"{card['parameters']:,} parameters; {card['model']['window']}-frame windows",
        f"- Training data: {card['training']['panel_sessions']} generated switch-panel sessions (shuffled scripts, jittered "
        f"layouts) and {card['training']['assembly_sessions']} control-cabinet assemblies, seed {card['training']['seed']}, "
        "through the real perception stage",
        "",
        f"## Held-out sessions ({held['sessions']}, seeds never used in training)",
        "",
        f"- Per-frame accuracy: {held['frame_accuracy']:.2%}",
        f"- After post-processing: Edit {held['edit']:.2f}, F1@10 {held['f1@10']:.3f}, F1@25 {held['f1@25']:.3f}, F1@50 {held['f1@50']:.3f}",
        "",
        "## Confusion matrix (frames; rows: truth, columns: predicted)",
        "",
        "| | " + " | ".join(classes) + " |",
        "|---" * (len(classes) + 1) + "|",
    ]
    for name, row in zip(classes, held["confusion"]):
        lines.append(f"| {name} | " + " | ".join(str(v) for v in row) + " |")
    weights.with_suffix(".card.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
