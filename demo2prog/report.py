"""A self-contained HTML report of one compile: what was recognised, what became of it.

Sections: a timeline (hand speed, grasp type per frame and the grasp classifier's
probability band, primitives, actions and the ground-truth labels where the recording
has them) as inline SVG, keyframes (the colour
frames at grasps and releases with the hands drawn, demo2prog/keyframes.py, where the
recording has images and the caller drew them), the scores against those labels, the
objects (where their poses came from), the classified actions, the tasks, the programs
with their source map and the emitted code, and the validation result
(OUT/validation/report.json and its image, written by `demo2prog validate`) or "not
validated".

The output is deterministic: the SVG carries no date and fixed element ids.
"""

from __future__ import annotations

import base64
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, Sequence

import numpy as np

from demo2prog import __version__
from demo2prog.ir.actions import ClassifiedActions
from demo2prog.ir.features import Features
from demo2prog.ir.program import Programs
from demo2prog.ir.recording import CameraStream, Recording
from demo2prog.ir.segments import Segments
from demo2prog.ir.tasks import Tasks
from demo2prog.keyframes import SIDE_COLOURS, Keyframe, KeyInstant, draw_keyframes, key_instants

if TYPE_CHECKING:
    from demo2prog.perception.hands.estimator import HandFrame

PRIMITIVE_COLOURS = {"NoGrasp": "#eeeeee", "open": "#eeeeee", "closed": "#4c72b0", "Idle": "#d9d9d9", "Grasp": "#4c72b0", "Move": "#55a868", "Hold": "#dd8452", "Release": "#c44e52"}
VALIDATION_REPORT = "report.json"


@dataclass
class ReportData:
    demo: str
    cell: str
    recording: Recording  # labels, objects, times (hand and image data are not needed)
    features: Features
    segments: Segments
    actions: ClassifiedActions
    tasks: Tasks
    programs: Programs
    artifacts: dict[str, str]
    warnings: list[str]
    unwritten: dict[str, str]  # target -> why it wrote nothing
    keyframes: list[Keyframe] | None = None  # None: the images were not searched for hands (keyframes.draw_keyframes)

    @classmethod
    def from_result(cls, demo: str, cell: str, result) -> "ReportData":
        """From a CompileResult."""
        artifacts = {k: v for k, v in result.artifacts.items() if not k.startswith("ir/")}
        keyframes = None
        if result.hand_frames is not None:
            keyframes = searched_keyframes(result.recording.cameras[0], key_instants(result.segments, result.actions), result.hand_frames)
        return cls(
            demo, cell, result.recording, result.features, result.segments, result.actions, result.tasks, result.programs, artifacts,
            result.warnings, result.unwritten, keyframes,
        )  # fmt: skip

    @classmethod
    def from_stages(
        cls, demo: str, cell, perceived, segments, classified, lowered, artifacts: dict[str, str], warnings: list[str], unwritten: dict[str, str],
    ) -> "ReportData":
        """From the outputs of the build's stages (demo2prog/pipeline.py)."""
        return cls(demo, cell.name, perceived.recording, perceived.features, segments, classified.actions, classified.tasks, lowered.programs, artifacts, warnings, unwritten)


def searched_keyframes(stream: CameraStream, instants: Sequence[KeyInstant], hand_frames: Sequence[HandFrame]) -> list[Keyframe]:
    """The keyframes among the images the hand stage searched: each frame decoded again from
    `stream` (the one searched), its hands as the estimator found them."""
    found = {frame.t_ns: frame.hands for frame in hand_frames}
    frames = ((frame.t_ns, frame.rgb) for frame in stream.frames() if frame.t_ns in found)
    return draw_keyframes(instants, frames, lambda t_ns, _rgb: found[t_ns])


def render(data: ReportData, validation: Path | None = None) -> str:
    import jinja2

    from demo2prog.ir.listing import listing
    from demo2prog.resources import templates_dir

    environment = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates_dir() / "report")), autoescape=True, keep_trailing_newline=True, undefined=jinja2.StrictUndefined
    )
    start = data.recording.start_ns
    context = {
        "version": __version__,
        "demo": Path(data.demo).name,
        "cell": data.cell,
        "duration": (data.recording.end_ns - start) / 1e9,
        "timeline": timeline_svg(data),
        "keyframes": [_keyframe(k, start) for k in data.keyframes or []],
        "keyframes_missing": _keyframes_missing(data),
        "side_colours": [(side, "rgb({}, {}, {})".format(*colour)) for side, colour in SIDE_COLOURS.items()],
        "scores": _scores(data),
        "objects": [_object_row(o) for o in data.recording.objects],
        "actions": [_action_row(a, start) for a in data.actions.actions],
        "tasks": [_task_row(t, start) for t in data.tasks.tasks],
        "programs": [_program_row(p) for p in data.programs.programs],
        "program_listing": listing(data.programs) if data.programs.programs else "",
        "cycle_time": data.programs.cycle_time,
        "artifacts": sorted(data.artifacts.items()),
        "unwritten": sorted(data.unwritten.items()),
        "taught": len(data.segments.taught),
        "warnings": data.warnings,
        "validation": read_validation(validation),
    }
    return environment.get_template("report.html.j2").render(**context)


# ------------------------------------------------------------------------ sections


def _seconds(t_ns: int, start: int) -> float:
    return (t_ns - start) / 1e9


def _keyframe(keyframe: Keyframe, start: int) -> dict[str, Any]:
    events = ", ".join(f"{i.action} {i.event} ({i.hand}, {_seconds(i.t_ns, start):.2f} s)" for i in keyframe.instants)
    hands = ", ".join(f"{side} hand {score:.2f}" for side, score in keyframe.hands) or "no hand found"
    return {"caption": f"{events}; frame at {_seconds(keyframe.t_ns, start):.2f} s: {hands}", "data": base64.b64encode(keyframe.jpeg).decode("ascii")}


def _keyframes_missing(data: ReportData) -> str | None:
    """Why the report shows no keyframes, in one line (None: it shows some)."""
    if not any(len(camera.color_t_ns) for camera in data.recording.cameras):
        return "The recording has no colour images."
    if data.keyframes is None:
        return "The colour images were not searched for hands."
    if not data.keyframes:
        return "No action was recognised: no grasp or release to show."
    return None


def _object_row(track) -> dict[str, Any]:
    """An object, where its poses came from (a topic, the cell, inferred-from-hand) and its first and last position."""
    def point(position) -> str:
        return "(" + ", ".join(f"{v:.3f}" for v in position) + ")"

    return {"id": track.id, "class": track.owl_class, "source": track.source, "first": point(track.position[0]), "last": point(track.position[-1])}


def _action_row(item, start: int) -> dict[str, Any]:
    a = item.action
    return {
        "id": a.id, "hand": a.hand, "start": _seconds(a.start_ns, start), "end": _seconds(a.end_ns, start), "class": item.owl_class,
        "inferred": ", ".join(item.inferred_classes), "grasp": a.grasp_type, "pick": a.pick_object or "", "place": a.place_object or "",
    }


def _task_row(task, start: int) -> dict[str, Any]:
    return {
        "id": task.id, "action": task.action_id, "type": task.task_type, "skill": task.skill, "robot": task.robot, "device": task.device,
        "start": _seconds(task.start_ns, start), "end": _seconds(task.end_ns, start),
        "parameters": ", ".join(f"{p.name}={p.value}" for p in task.parameters),
    }


def _program_row(program) -> dict[str, Any]:
    sources = sorted({i.source.describe() for i in program.instructions if getattr(i, "source", None) is not None})
    return {"name": program.name, "robot": program.robot, "controller": program.controller, "instructions": len(program.instructions),
            "cycle_time": program.cycle_time, "segments": ", ".join(sources)}


def _scores(data: ReportData) -> list[dict[str, Any]]:
    if not data.recording.labels:
        return []
    from demo2prog.evaluation import evaluate

    return [
        {"level": s.level, "edit": s.edit, "f1_10": s.f1[10], "f1_25": s.f1[25], "f1_50": s.f1[50], "predicted": s.predicted, "truth": s.truth}
        for s in evaluate(data)
    ]


def read_validation(folder: Path | None) -> dict[str, Any] | None:
    """The validation report in `folder`: report.json (its scalar fields, and for each list
    how many entries it has and how many are not ok), report.txt, the PNG images."""
    if folder is None or not (folder / VALIDATION_REPORT).is_file():
        return None
    try:
        report = json.loads((folder / VALIDATION_REPORT).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        return {"error": f"cannot read {VALIDATION_REPORT}: {error}", "fields": [], "images": [], "text": None}
    report = report if isinstance(report, dict) else {"report": report}
    fields = [(key, _summary(value)) for key, value in report.items()]
    text_file = folder / "report.txt"
    images = [{"name": p.name, "data": base64.b64encode(p.read_bytes()).decode("ascii")} for p in sorted(folder.glob("*.png"))]
    return {
        "error": None,
        "status": report.get("ok", report.get("passed", report.get("status"))),
        "fields": fields,
        "text": text_file.read_text(encoding="utf-8") if text_file.is_file() else None,
        "images": images,
    }


def _summary(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, list) and all(isinstance(v, dict) for v in value):
        failing = sum(1 for v in value if v.get("ok") is False)
        return f"{len(value)} entries" + (f", {failing} not ok" if failing else "")
    return json.dumps(value, sort_keys=True)


# ------------------------------------------------------------------------ timeline


def timeline_svg(data: ReportData) -> str:
    """Hand speed, grasp type, primitives, actions and labels over time, one panel per hand."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    start = data.recording.start_ns
    hands = _tracks(data)
    rows = max(1, len(hands))
    with matplotlib.rc_context({"svg.hashsalt": "demo2prog", "svg.fonttype": "none", "font.size": 8}):
        figure, axes = plt.subplots(rows, 1, figsize=(11, 3.2 * rows), squeeze=False, sharex=True)
        names = sorted({g for track in hands for g in track.grasp} | {p.kind.value for p in data.segments.primitives} | {a.owl_class for a in data.actions.actions}
                       | {label.label for label in data.recording.labels})
        palette = {name: PRIMITIVE_COLOURS.get(name, _colour(i)) for i, name in enumerate(names)}
        for axis, track in zip(axes[:, 0], hands):
            _hand_panel(axis, data, track, start, palette)
        shown = sorted({g for track in hands for g in track.grasp} | {p.kind.value for p in data.segments.primitives})
        if shown:
            from matplotlib.patches import Patch

            handles = [Patch(facecolor=palette[n], label=n) for n in shown]
            axes[0, 0].legend(handles=handles, loc="upper right", ncols=min(len(handles), 6), fontsize=6, title="grasp types and primitives", title_fontsize=6)
        if not hands:
            axes[0, 0].text(0.5, 0.5, "no hand or robot motion", ha="center", va="center", transform=axes[0, 0].transAxes)
        axes[-1, 0].set_xlabel("time since the recording started (s)")
        figure.tight_layout()
        buffer = io.StringIO()
        figure.savefig(buffer, format="svg", metadata={"Date": None, "Creator": None})
        plt.close(figure)
    svg = buffer.getvalue()
    return svg[svg.index("<svg"):]


class _Track(NamedTuple):
    """What a panel of the timeline shows of a hand (or of the robot led by hand)."""

    side: str
    t_s: np.ndarray
    speed: np.ndarray
    grasp: list[str]  # per frame: its grasp type (the gripper's state for a robot)
    top_probability: np.ndarray  # per frame: the grasp classifier's probability of its most probable class (empty: none)
    grasp_probability: np.ndarray  # per frame: its probability of the frame's grasp type


def _tracks(data: ReportData) -> list[_Track]:
    start = data.recording.start_ns
    features = data.features
    tracks = []
    for hand in features.hands:
        grasp = [features.grasp_classes[i] for i in hand.grasp]
        tracks.append(_Track(hand.side, (hand.t_ns - start) / 1e9, hand.speed, grasp, hand.top_probability(), hand.grasp_probability()))
    if features.tcp is not None:
        tcp = features.tcp
        closed = ["closed" if c else "open" for c in tcp.closed]
        tracks.append(_Track(f"robot {tcp.robot}", (tcp.t_ns - start) / 1e9, tcp.speed, closed, np.zeros(0), np.zeros(0)))
    return tracks


def _hand_panel(axis, data: ReportData, track: _Track, start: int, palette: dict[str, str]) -> None:
    side, t_s, speed, grasp = track.side, track.t_s, track.speed, track.grasp
    axis.plot(t_s, speed, color="#333333", linewidth=0.8)
    axis.set_ylabel(f"{side}: speed (m/s)")
    peak = float(np.nanmax(speed)) if len(speed) else 1.0
    peak = peak if np.isfinite(peak) and peak > 0 else 1.0
    top = peak * 1.35  # room for the legend
    band = top * 0.12
    hand = side if side in ("left", "right") else None
    confidence = [("p(grasp)", [])] if len(track.top_probability) else []
    lanes = [("grasp", _runs(t_s, grasp)), *confidence, ("primitives", _primitive_runs(data, hand, start)), ("actions", _action_runs(data, hand, start))]
    truth = [(l.label, _seconds(l.start_ns, start), _seconds(l.end_ns, start)) for l in data.recording.labels if l.level == "action" and (hand is None or l.hand == hand)]
    if truth:
        lanes.append(("labels", truth))
    ticks = []
    for lane, (title, runs) in enumerate(lanes):
        low = -band * (lane + 1) * 1.3
        ticks.append((low + band / 2, title))
        for name, begin, end in runs:
            axis.broken_barh([(begin, max(end - begin, 1e-3))], (low, band), facecolors=palette[name], edgecolors="white", linewidth=0.3)
            if title in ("actions", "labels") and end - begin > 0.8:
                axis.text((begin + end) / 2, low + band / 2, name, ha="center", va="center", fontsize=6, clip_on=True)
    if confidence:
        _probability_band(axis, track, -band * (lanes.index(confidence[0]) + 1) * 1.3, band)
    axis.set_yticks([t for t, _ in ticks] + [0, peak], [n for _, n in ticks] + ["0", f"{peak:.2f}"])
    axis.set_ylim(-band * (len(lanes) + 1) * 1.3, top * 1.05)
    axis.grid(axis="x", color="#eeeeee")


def _probability_band(axis, track: _Track, low: float, height: float) -> None:
    """The grasp classifier's confidence in a lane from `low`, `height` high for probability
    1: shaded up to the top class's probability, a line at that of the grasp type shown
    (below the shading where the decoding held a type through doubtful frames)."""
    key = track.side.replace(" ", "-")
    axis.fill_between(track.t_s, low, low + height * track.top_probability, color="#9fb3c8", linewidth=0, step="mid", gid=f"grasp-probability-{key}")
    axis.plot(track.t_s, low + height * track.grasp_probability, color="#1f3b57", linewidth=0.5, drawstyle="steps-mid", gid=f"grasp-shown-probability-{key}")
    axis.hlines([low, low + height], track.t_s[0], track.t_s[-1], colors="#dddddd", linewidth=0.3)


def _runs(t_s: np.ndarray, values: list[str]) -> list[tuple[str, float, float]]:
    """Runs of equal values as (value, start s, end s)."""
    if not len(t_s):
        return []
    changes = [0] + [i for i in range(1, len(values)) if values[i] != values[i - 1]] + [len(values)]
    return [(values[a], float(t_s[a]), float(t_s[min(b, len(t_s) - 1)])) for a, b in zip(changes[:-1], changes[1:])]


def _primitive_runs(data: ReportData, hand: str | None, start: int) -> list[tuple[str, float, float]]:
    return [(p.kind.value, _seconds(p.start_ns, start), _seconds(p.end_ns, start)) for p in data.segments.primitives if hand is None or p.hand == hand]


def _action_runs(data: ReportData, hand: str | None, start: int) -> list[tuple[str, float, float]]:
    return [
        (a.owl_class, _seconds(a.action.start_ns, start), _seconds(a.action.end_ns, start))
        for a in data.actions.actions
        if hand is None or a.action.hand in (hand, "both")
    ]


def _colour(index: int) -> str:
    from matplotlib import colormaps

    red, green, blue, _ = colormaps["tab20"](index % 20)
    return f"#{int(red * 255):02x}{int(green * 255):02x}{int(blue * 255):02x}"
