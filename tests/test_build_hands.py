"""`demo2prog build` with hands estimated from images (issue 17): the manifest options
`fov`, `hand_length` and `image_fps`, checked as the command line checks them, given to
the hands stage, and keying exactly the stages that read them.

The always-run builds use a kinesthetic example (its hands stage estimates nothing) and
a recording of plain colour images (no hand in them: MediaPipe finds no drawn hand);
the one that needs hands found reads a real clip from ../shared/real-video/ when it is
there, at 5 frames a second."""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from demo2prog import ros_msgs
from demo2prog.build.graph import DEPENDS, INPUTS, JobSpec, compile_options, stage_key
from demo2prog.build.manifest import Job, load_manifest
from demo2prog.build.runner import BuildOptions, run_build
from demo2prog.cli import main
from demo2prog.diagnostics import DemoError
from demo2prog.ir.geometry import Pose
from demo2prog.perception.hands.models import missing_files
from demo2prog.synth.writer import RecordingWriter, tf_transform

from conftest import ROOT
from test_hand_stage import _overhead_camera

DUPLO = ROOT / "examples" / "duplo_tower"
REAL_CELL_DIR = ROOT / "benchmarks" / "real_video"
REAL_VIDEO = Path(os.environ.get("DEMO2PROG_REAL_VIDEO", ROOT.parent / "shared" / "real-video"))
COLOR = "/camera/color/image_raw"
needs_models = pytest.mark.skipif(bool(missing_files()), reason="the hand models are not installed")


def _manifest(folder: Path, demo: str, cell: str, options: str = "") -> Path:
    manifest = folder / "demo2prog.toml"
    manifest.write_text(
        f'[build]\noutput = "out/{{demo}}"\ncache = "cache"\n\n[options]\n{options}\n[[demo]]\nfile = "{demo}"\ncell = "{cell}"\n',
        encoding="utf-8",
    )
    return manifest


def _with_options(manifest: Path, options: str) -> Path:
    """The manifest with its [options] replaced."""
    text = manifest.read_text(encoding="utf-8")
    head, _, rest = text.partition("[options]\n")
    manifest.write_text(head + "[options]\n" + options + "\n" + rest[rest.index("[[demo]]") :], encoding="utf-8")
    return manifest


def _build(manifest: Path, **options):
    return run_build(load_manifest(str(manifest)), BuildOptions(**options))


def _images_only(path: Path, frames: int = 10) -> str:
    """An MCAP recording of plain rgb8 images at 10 a second, the camera placed by
    /tf_static 0.8 m over the world origin looking down; no camera info, no hands."""
    start, height, width = 1_000_000_000, 120, 160
    with path.open("wb") as stream:
        writer = RecordingWriter(stream)
        writer.json_channel("/demo/info", "demo2prog/Info")
        writer.ros2_channel("/tf_static", "tf2_msgs/msg/TFMessage")
        writer.ros2_channel(COLOR, "sensor_msgs/msg/Image")
        writer.write("/demo/info", start, {"format": "demo2prog/recording@1", "world_frame": "world", "task": "nothing"})
        camera = Pose((0.0, -0.1, 0.8), (1.0, 0.0, 0.0, 0.0))
        writer.write("/tf_static", start, {"transforms": [tf_transform(start, "world", "camera", camera)]})
        for k in range(frames):
            t_ns = start + k * 100_000_000
            pixels = np.full((height, width, 3), 80 + 10 * k, np.uint8)
            header = {"stamp": ros_msgs.stamp(t_ns), "frame_id": "camera"}
            image = {"header": header, "height": height, "width": width, "encoding": "rgb8", "is_bigendian": 0, "step": 3 * width, "data": pixels.tobytes()}
            writer.write(COLOR, t_ns, image)
        writer.finish()
    return str(path)


# ------------------------------------------------------------------ the manifest


@pytest.mark.parametrize(
    "option, message",
    [
        ('fov = "wide"', "option 'fov' must be a number"),
        ("fov = true", "option 'fov' must be a number"),
        ("fov = 0.5", "option 'fov' is 0.5; it must be 1..170 degrees (the camera's horizontal field of view)"),
        ("fov = 171", "option 'fov' is 171; it must be 1..170 degrees"),
        ("fov = nan", "option 'fov' is nan; it must be 1..170 degrees"),
        ("hand_length = [0.2]", "option 'hand_length' must be a number"),
        ("hand_length = 0.05", "option 'hand_length' is 0.05; it must be 0.1..0.3 m (wrist crease to middle fingertip)"),
        ("hand_length = 18", "option 'hand_length' is 18; it must be 0.1..0.3 m"),
        ('image_fps = "5"', "option 'image_fps' must be a number"),
        ("image_fps = 0", "option 'image_fps' is 0; it must be a finite number above 0 (images a second)"),
        ("image_fps = -2.5", "option 'image_fps' is -2.5; it must be a finite number above 0"),
        ("image_fps = inf", "option 'image_fps' is inf; it must be a finite number above 0"),
    ],
)
def test_a_bad_hand_stage_option_is_a_one_line_error_at_its_line(tmp_path, option, message):
    shutil.copy(DUPLO / "demo.mcap", tmp_path / "demo.mcap")
    shutil.copy(DUPLO / "cell.yaml", tmp_path / "cell.yaml")
    manifest = _manifest(tmp_path, "demo.mcap", "cell.yaml", f"confidence = 0.5\n{option}\n")
    line = manifest.read_text().splitlines().index(option) + 1
    with pytest.raises(DemoError) as caught:
        load_manifest(str(manifest))
    assert caught.value.where is not None and caught.value.where.line == line
    assert message in str(caught.value)
    out = CliRunner().invoke(main, ["build", "--manifest", str(manifest)])
    assert out.exit_code == 2 and out.stderr.strip() == f"demo2prog: error: {manifest}:{line}: {caught.value.message}"
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_hand_stage_options_at_their_bounds_are_numbers_the_compile_options_take(tmp_path):
    shutil.copy(DUPLO / "demo.mcap", tmp_path / "demo.mcap")
    shutil.copy(DUPLO / "cell.yaml", tmp_path / "cell.yaml")
    for fov, hand_length in ((1, 0.1), (170, 0.3)):
        manifest = _manifest(tmp_path, "demo.mcap", "cell.yaml", f"fov = {fov}\nhand_length = {hand_length}\nimage_fps = 2\n")
        options = load_manifest(str(manifest)).options
        assert options == {"fov": float(fov), "hand_length": hand_length, "image_fps": 2.0}
        assert all(type(options[k]) is float for k in options)  # 170 and 170.0: one value, one cache key
        compiled = compile_options(options, ("urscript",))
        assert (compiled.hands.fov, compiled.hands.hand_length, compiled.image_fps) == (fov, hand_length, 2.0)
    unset = compile_options({}, ("urscript",))
    assert (unset.hands.fov, unset.hands.hand_length, unset.image_fps) == (None, None, None)


# ------------------------------------------------------------------ the keys


def _spec(options: dict) -> JobSpec:
    inputs = {name: f"digest of {name}" for name in {i for stage in INPUTS.values() for i in stage} | {"source"}}
    job = Job("j", "demo.mcap", "cell.yaml", "cell", None, "out")
    return JobSpec(job, ("rapid", "urscript"), {"emit_ir": True, "validate": True, "report": True, **options}, inputs)


def _keys(options: dict) -> dict[str, str]:
    """Every stage's key (the recording's too), from fixed digests of the outputs it reads."""
    spec = _spec(options)
    digests = {stage: f"output of {stage}" for stage in ("recording", *spec.stages())}
    return {stage: stage_key(spec, stage, digests) for stage in ("recording", *spec.stages())}


@pytest.mark.parametrize(
    "option, value, keyed",
    [
        ("fov", 60.0, {"hands"}),
        ("hand_length", 0.2, {"hands"}),
        ("image_fps", 5.0, {"hands", "recording"}),  # it subsamples the images perception finds markers in
        ("velocity_threshold", 0.4, {"segmentation"}),
        ("confidence", 0.7, {"perception"}),
    ],
)
def test_an_option_keys_exactly_the_stages_that_read_it(option, value, keyed):
    before, after = _keys({}), _keys({option: value})
    assert {stage for stage in before if before[stage] != after[stage]} == keyed


def test_the_stages_that_read_the_recordings_hands_read_the_hands_stage():
    # the hands stage's output goes into the recording, whose key does not hold it: a stage
    # reading the hands keys on the hands stage's output, so a new `fov` reaches it only
    # when the estimated hands change, and never reaches the taxonomy (objects only)
    assert "hands" in DEPENDS["perception"] and "hands" in DEPENDS["ir"]
    assert "hands" not in DEPENDS["taxonomy"]
    spec = _spec({})
    digests = {stage: f"output of {stage}" for stage in ("recording", *spec.stages())}
    changed = {**digests, "hands": "other hands"}
    assert {s for s in spec.stages() if stage_key(spec, s, digests) != stage_key(spec, s, changed)} == {"perception", "ir", "report"}


def test_a_cell_with_appearances_searches_the_images_between_the_taxonomy_and_perception():
    plain, seeing = _spec({}), dataclasses.replace(_spec({}), appearances=True)
    assert "appearance" not in plain.stages()
    assert seeing.stages()[:4] == ["hands", "taxonomy", "appearance", "perception"]
    digests = {stage: f"output of {stage}" for stage in ("recording", *seeing.stages())}
    changed = {**digests, "appearance": "other sightings"}
    rerun = {s for s in seeing.stages() if stage_key(seeing, s, digests) != stage_key(seeing, s, changed)}
    assert rerun == {"perception"}  # it alone reads the sightings; what follows reads its output
    fov = dataclasses.replace(seeing, options={**seeing.options, "fov": 60.0})
    assert {s for s in seeing.stages() if stage_key(seeing, s, digests) != stage_key(fov, s, digests)} == {"hands", "appearance"}


def _crop(path: Path, shade: int) -> None:
    import cv2

    pixels = np.zeros((16, 16, 3), np.uint8)
    pixels[4:12, 4:12] = shade
    assert cv2.imwrite(str(path), pixels)


def test_an_appearance_crops_pixels_are_in_the_appearance_stages_key_not_the_hands(tmp_path):
    """The cell's digests hash the cell as loaded, a crop's pixels with it: another image
    under the same file name searches the images again; the hands stay cached."""
    from demo2prog.build.cache import Cache
    from demo2prog.build.runner import Inputs

    shutil.copy(DUPLO / "demo.mcap", tmp_path / "demo.mcap")
    text = (DUPLO / "cell.yaml").read_text(encoding="utf-8")
    text = text.replace("  DuploBasePlate: {size: [0.19, 0.19, 0.01]}", "  DuploBasePlate: {size: [0.19, 0.19, 0.01], appearance: {image: crop.png}}")
    (tmp_path / "cell.yaml").write_text(text, encoding="utf-8")
    manifest = load_manifest(str(_manifest(tmp_path, "demo.mcap", "cell.yaml")))

    def keys(shade: int) -> dict[str, str]:
        _crop(tmp_path / "crop.png", shade)
        spec = Inputs(Cache(str(tmp_path / "cache")), {}).spec(manifest.jobs[0], {})
        assert spec.appearances
        digests = {stage: f"output of {stage}" for stage in spec.stages()} | {"recording": "decoded"}
        return {stage: stage_key(spec, stage, digests) for stage in spec.stages()}

    dark, light = keys(60), keys(200)
    assert dark["hands"] == light["hands"]
    assert dark["appearance"] != light["appearance"] and keys(60) == dark


# ------------------------------------------------------------------ builds


@pytest.fixture(scope="module")
def kinesthetic(tmp_path_factory):
    """The Duplo example (taught by hand: the hands stage estimates nothing), built once."""
    folder = tmp_path_factory.mktemp("kinesthetic")
    shutil.copy(DUPLO / "demo.mcap", folder / "demo.mcap")
    shutil.copy(DUPLO / "cell.yaml", folder / "cell.yaml")
    manifest = _manifest(folder, "demo.mcap", "cell.yaml")
    result = _build(manifest).results[0]
    assert result.status == "built" and result.built[0] == "hands", result
    return manifest, result.built


def _copy(kinesthetic, tmp_path: Path) -> Path:
    manifest, _ = kinesthetic
    shutil.copytree(manifest.parent, tmp_path / "p")
    return tmp_path / "p" / manifest.name


@pytest.mark.parametrize("options", ["fov = 60", "hand_length = 0.2", "fov = 75.5\nhand_length = 0.16"])
def test_a_new_fov_or_hand_length_reruns_the_hands_stage_alone(kinesthetic, tmp_path, options):
    manifest = _with_options(_copy(kinesthetic, tmp_path), options)
    before = {p: p.read_bytes() for p in (manifest.parent / "out").rglob("*") if p.is_file()}
    result = _build(manifest).results[0]
    assert result.built == ["hands"]  # it estimates nothing again: the same output, so no other stage runs
    assert result.cached == kinesthetic[1][1:]
    assert {p: p.read_bytes() for p in (manifest.parent / "out").rglob("*") if p.is_file()} == before


def test_a_new_velocity_threshold_takes_the_hands_from_the_cache(kinesthetic, tmp_path):
    manifest = _with_options(_copy(kinesthetic, tmp_path), "fov = 60\nvelocity_threshold = 0.35")
    _build(manifest)
    result = _build(_with_options(manifest, "fov = 60\nvelocity_threshold = 0.4")).results[0]
    assert result.cached[:3] == ["hands", "taxonomy", "perception"] and result.built[0] == "segmentation"


def test_a_new_image_fps_decodes_the_recording_again(kinesthetic, tmp_path):
    result = _build(_with_options(_copy(kinesthetic, tmp_path), "image_fps = 5")).results[0]
    # the recording's key holds image_fps: the stages reading it run again and, with no
    # images in this recording, give the same outputs, so the rebuild stops there
    assert result.built == ["hands", "taxonomy", "perception"]
    assert result.cached[0] == "segmentation"


@needs_models
def test_the_manifests_fov_and_image_fps_reach_the_hand_estimator(tmp_path):
    _images_only(tmp_path / "images.mcap")
    (tmp_path / "cell.yaml").write_text(_uncalibrated_real_cell(), encoding="utf-8")
    shutil.copy(REAL_CELL_DIR / "tableware.owl", tmp_path / "tableware.owl")
    manifest = _manifest(tmp_path, "images.mcap", "cell.yaml")
    located = f"{tmp_path / 'images.mcap'}:{COLOR}: "
    unknown = _build(manifest).results[0]  # no camera info, no calibration: the intrinsics are unknown
    assert unknown.status == "failed" and unknown.exit_status == 2
    assert unknown.error.startswith(located + "the colour images of camera 'camera' have no camera model")
    with_fov = _build(_with_options(manifest, "fov = 60")).results[0]
    assert with_fov.exit_status == 2 and with_fov.error == located + f"no hand found in 10 frames of {COLOR}"
    subsampled = _build(_with_options(manifest, "fov = 60\nimage_fps = 5")).results[0]
    assert subsampled.error == located + f"no hand found in 5 frames of {COLOR}"
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ on a real clip


@needs_models
def test_on_a_real_clip_a_new_hand_length_reruns_the_estimator_and_perception_not_the_taxonomy(tmp_path):
    clip = REAL_VIDEO / "Reach.mp4"
    if not clip.is_file():
        pytest.skip(f"{clip} is not there")
    shutil.copy(clip, tmp_path / "reach.mp4")
    shutil.copy(REAL_CELL_DIR / "tableware.owl", tmp_path / "tableware.owl")
    _overhead_camera(tmp_path / "camera.yaml")
    (tmp_path / "cell.yaml").write_text(_uncalibrated_real_cell() + "\ncameras:\n  camera: {calibration: camera.yaml}\n", encoding="utf-8")
    manifest = _manifest(tmp_path, "reach.mp4", "cell.yaml", "image_fps = 5\nhand_length = 0.18\n")
    _build(manifest)  # it reaches no action: the job fails at segmentation, its earlier stages are kept
    assert _plan(manifest).cached == ["hands", "taxonomy", "perception"]
    longer = _with_options(manifest, "image_fps = 5\nhand_length = 0.2")
    planned = _plan(longer)
    assert planned.cached == ["taxonomy"] and planned.to_run[:2] == ["hands", "perception"]
    _build(longer)
    assert _plan(longer).cached == ["hands", "taxonomy", "perception"]
    assert _plan(_with_options(manifest, "image_fps = 5\nhand_length = 0.2\nvelocity_threshold = 0.4")).cached == ["hands", "taxonomy", "perception"]


def _uncalibrated_real_cell() -> str:
    """The real clip's cell without its `cameras:` section (the camera from the mat's corners)."""
    cell = (REAL_CELL_DIR / "primitive_actions.cell.yaml").read_text(encoding="utf-8")
    stripped = re.sub(r"^cameras:\n(?:[ \t]+.*\n?)*", "", cell, flags=re.MULTILINE)
    assert "\ncameras:" not in stripped
    return stripped


def _plan(manifest: Path):
    return next(iter(_build(manifest, dry_run=True).plans.values()))

