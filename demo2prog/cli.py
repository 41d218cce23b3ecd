"""Command line: `demo2prog <verb>`. Results on stdout, diagnostics on stderr.

Exit status: 0 ok, 1 a check failed, 2 bad usage or bad input. Heavy modules (numpy
stages, owlready2, templates) are imported inside the commands so `--help` is instant.
"""

from __future__ import annotations

import json
import sys
from typing import Any, Callable

import click

from demo2prog import __version__
from demo2prog.diagnostics import DemoError, note, warn

TARGET_NAMES = ("rapid", "urscript", "pddl", "crcl")


def _fail(error: DemoError) -> None:
    click.echo(f"demo2prog: error: {error}", err=True)
    sys.exit(error.exit_status)


def _guarded(work: Callable[[], Any]) -> Any:
    try:
        return work()
    except DemoError as error:
        _fail(error)
    except KeyboardInterrupt:
        click.echo("demo2prog: interrupted", err=True)
        sys.exit(130)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="demo2prog")
def main() -> None:
    """Compile recorded demonstrations into robot programs (RAPID, URScript, PDDL, CRCL)."""


# ------------------------------------------------------------------------- synth


@main.command()
@click.argument("scenario")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="MCAP file to write.")
@click.option("--seed", default=1, show_default=True, type=int, help="Random seed: same seed, same file.")
@click.option(
    "--objects-on",
    type=click.Choice(["objects", "tf"]),
    default="objects",
    show_default=True,
    help="Publish object poses as JSON on /demo/objects or as tf2_msgs/TFMessage on /tf.",
)
def synth(scenario: str, output: str, seed: int, objects_on: str) -> None:
    """Generate a demonstration of SCENARIO (e.g. control-cabinet) as an MCAP recording."""
    from demo2prog.synth import SCENARIOS, generate, write_demonstration

    if scenario not in SCENARIOS:
        _fail(DemoError(scenario, f"unknown scenario; available: {', '.join(sorted(SCENARIOS))}"))
    demo = generate(SCENARIOS[scenario](), seed)
    write_demonstration(demo, output, object_channel=objects_on)
    actions = sum(1 for label in demo.labels if label.level == "action")
    duration = (demo.end_ns - int(demo.hands[0].t_ns[0])) / 1e9
    click.echo(f"{output}: {scenario}, seed {seed}, {actions} actions, {duration:.1f} s")


# ------------------------------------------------------------------------- train


@main.group()
def train() -> None:
    """Train the models that ship with demo2prog (on data the project generates)."""


@train.command("grasp")
@click.option("-o", "--output", default=None, help="Weights file (default: the shipped demo2prog/models/grasp_lstm.pt).")
@click.option("--seed", default=7, show_default=True, type=int)
@click.option("--epochs", default=14, show_default=True, type=click.IntRange(min=1))
@click.option("--windows", default=24000, show_default=True, type=click.IntRange(min=100), help="Training windows of 30 frames.")
def train_grasp(output: str | None, seed: int, epochs: int, windows: int) -> None:
    """Train the grasp-type LSTM and write its weights and model card."""
    from pathlib import Path

    from demo2prog.perception.grasp_model import DEFAULT_WEIGHTS
    from demo2prog.perception.grasp_training import TrainSpec, train

    target = Path(output) if output else DEFAULT_WEIGHTS
    spec = TrainSpec(seed=seed, epochs=epochs, train_windows=windows)
    with click.progressbar(length=epochs, label="training", file=sys.stderr) as bar:

        def report(epoch: int, loss: float, accuracy: float) -> None:
            bar.label = f"epoch {epoch + 1}/{epochs}: loss {loss:.4f}, validation {accuracy:.2%}"
            bar.update(1)

        card = train(spec, target, report)
    held = card["held_out"]
    click.echo(
        f"{target}: held-out accuracy {held['valid_frames']:.2%} on tracked frames "
        f"({held['lost_frames_share']:.0%} lost; left {held['left_hands']:.2%}, right {held['right_hands']:.2%}, "
        f"small {held['small_hands']:.2%}, large {held['large_hands']:.2%})"
    )


# ----------------------------------------------------------------------- compile


def _compile_options(target, emit_ir, crcl_xml, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier="lstm"):
    from demo2prog.frontend import TopicMap
    from demo2prog.perception import PerceptionOptions
    from demo2prog.pipeline import CompileOptions
    from demo2prog.segmentation import SegmentationOptions

    targets = None
    if target:
        targets = tuple(t.strip() for t in target.split(",") if t.strip())
    return CompileOptions(
        targets=targets,
        emit_ir=emit_ir,
        crcl_xml=crcl_xml,
        reasoner=reasoner,
        topics=TopicMap.from_options(topic),
        ontologies=tuple(ontology),
        perception=PerceptionOptions(grasp_classifier=grasp_classifier, confidence_threshold=confidence),
        segmentation=SegmentationOptions(velocity_threshold=velocity_threshold),
    )


def compile_options(function):
    options = [
        click.option("--cell", "cell", required=True, help="Cell description (YAML)."),
        click.option("--target", help=f"Comma-separated targets ({', '.join(TARGET_NAMES)}); default: all the cell supports."),
        click.option("--reasoner", type=click.Choice(["hermit", "pellet"]), default="hermit", show_default=True),
        click.option("--topic", multiple=True, metavar="CHANNEL=/TOPIC", help="Read a channel from another topic, e.g. hands=/vision/hands."),
        click.option("--ontology", multiple=True, metavar="FILE", help="Extra OWL file with product-specific classes (repeatable)."),
        click.option("--confidence", default=0.5, show_default=True, type=click.FloatRange(0, 1), help="Hand frames below this tracker score are dropped."),
        click.option("--velocity-threshold", default=0.3, show_default=True, type=click.FloatRange(min=0, min_open=True), help="m/s separating Move from Grasp/Hold."),
        click.option("--grasp-classifier", type=click.Choice(["lstm", "prototype"]), default="lstm", show_default=True, help="The shipped LSTM, or the per-frame prototype baseline."),
    ]
    for option in reversed(options):
        function = option(function)
    return function


@main.command("compile")
@click.argument("demo")
@compile_options
@click.option("-o", "--output", required=True, help="Output directory (replaced as a whole).")
@click.option("--emit-ir", is_flag=True, help="Also write each stage's IR to OUT/ir/.")
@click.option("--crcl-xml", is_flag=True, help="Also write CRCL programs as XML (CRCLProgramInstance).")
@click.option("--json", "as_json", is_flag=True, help="Print a machine-readable summary.")
@click.option("--time-stages", is_flag=True, help="Print the time each stage took to stderr.")
def compile_command(demo, cell, target, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier, output, emit_ir, crcl_xml, as_json, time_stages):
    """Compile the demonstration DEMO (an MCAP file) into robot programs under OUTPUT."""

    def work():
        from demo2prog.pipeline import compile_demo, write_tree

        options = _compile_options(target, emit_ir, crcl_xml, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier)
        result = compile_demo(demo, cell, options)
        write_tree(result.artifacts, output)
        return result

    result = _guarded(work)
    for message in result.notes:
        note(message)
    for message in result.warnings:
        warn(message)
    if time_stages:
        for stage, seconds in result.stage_seconds.items():
            click.echo(f"{stage:>18}: {seconds * 1000:8.1f} ms", err=True)
    if as_json:
        click.echo(json.dumps(_summary(result, output), indent=2))
    else:
        for path in sorted(result.artifacts):
            click.echo(f"{output.rstrip('/')}/{path}")


def _summary(result, output: str) -> dict:
    return {
        "output": output,
        "artifacts": sorted(result.artifacts),
        "actions": [
            {
                "id": a.action.id,
                "class": a.owl_class,
                "hand": a.action.hand,
                "start_s": round((a.action.start_ns - result.recording.start_ns) / 1e9, 3),
                "end_s": round((a.action.end_ns - result.recording.start_ns) / 1e9, 3),
                "pick_object": a.action.pick_object,
                "place_object": a.action.place_object,
                "grasp_type": a.action.grasp_type,
            }
            for a in result.actions.actions
        ],
        "tasks": [{"id": t.id, "type": t.task_type, "robot": t.robot, "device": t.device} for t in result.tasks.tasks],
        "warnings": result.warnings,
        "notes": result.notes,
    }


# -------------------------------------------------------------------------- eval


@main.command("eval")
@click.argument("demo")
@compile_options
@click.option("--json", "as_json", is_flag=True, help="Print the scores as JSON.")
@click.option("--min-edit", type=float, default=None, help="Exit 1 if the action-level Edit score is below this.")
@click.option("--min-f1", type=float, default=None, help="Exit 1 if the action-level F1@50 is below this.")
def eval_command(demo, cell, target, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier, as_json, min_edit, min_f1):
    """Score the segmentation of DEMO against its /demo/labels: Edit and F1@{10,25,50}."""

    def work():
        from demo2prog.evaluation import evaluate
        from demo2prog.pipeline import compile_demo

        options = _compile_options("pddl", False, False, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier)
        result = compile_demo(demo, cell, options)
        if not result.recording.labels:
            raise DemoError(demo, f"no ground truth: the recording has no messages on {options.topics.labels}")
        return evaluate(result)

    scores = _guarded(work)
    if as_json:
        click.echo(json.dumps([_scores_json(s) for s in scores], indent=2))
    else:
        click.echo(f"{'level':<10} {'Edit':>7} {'F1@10':>7} {'F1@25':>7} {'F1@50':>7} {'segments':>9} {'truth':>6}")
        for s in scores:
            click.echo(f"{s.level:<10} {s.edit:7.2f} {s.f1[10]:7.3f} {s.f1[25]:7.3f} {s.f1[50]:7.3f} {s.predicted:9d} {s.truth:6d}")
    action = scores[0]
    if (min_edit is not None and action.edit < min_edit) or (min_f1 is not None and action.f1[50] < min_f1):
        click.echo(f"demo2prog: action-level scores below the thresholds (Edit {action.edit:.2f}, F1@50 {action.f1[50]:.3f})", err=True)
        sys.exit(1)


def _scores_json(scores) -> dict:
    return {
        "level": scores.level,
        "edit": round(scores.edit, 3),
        **{f"f1@{k}": round(v, 4) for k, v in scores.f1.items()},
        "segments": scores.predicted,
        "truth": scores.truth,
        "per_hand": {h: {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()} for h, d in scores.per_hand.items()},
    }


# ------------------------------------------------------------------------- check


@main.command()
@click.argument("demo")
@compile_options
@click.option("--golden", required=True, help="Directory of expected artifacts and IR.")
@click.option("--update", is_flag=True, help="Rewrite the golden directory from this compile (deliberately).")
def check(demo, cell, target, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier, golden, update):
    """Compile DEMO and compare every artifact and IR file with GOLDEN; exit 1 on any difference."""

    def work():
        from demo2prog.golden import compare, update_golden
        from demo2prog.pipeline import compile_demo

        options = _compile_options(target, True, True, reasoner, topic, ontology, confidence, velocity_threshold, grasp_classifier)
        result = compile_demo(demo, cell, options)
        if update:
            update_golden(result, golden)
            return None
        return compare(result, golden)

    report = _guarded(work)
    if report is None:
        click.echo(f"{golden}: updated")
        return
    if report.differences:
        click.echo(report.diff, nl=False)
        click.echo(f"demo2prog: {len(report.differences)} of {report.compared} golden files differ: {', '.join(report.differences)}", err=True)
        sys.exit(1)
    click.echo(f"{golden}: {report.compared} files match")


if __name__ == "__main__":  # pragma: no cover
    main()
