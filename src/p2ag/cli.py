"""The ``p2ag`` command. Thin: each command parses options and calls one stage's code.

Bad input raises :class:`p2ag.errors.InputError`; :func:`main` turns it into one line on
stderr and exit status 2. Heavy libraries (torch, mujoco, onnxruntime) are imported inside
the commands that need them, so ``p2ag --help`` stays fast.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer

os.environ.setdefault("OPENCV_LOG_LEVEL", "SILENT")  # before cv2 loads: faults are reported in one line

from p2ag.errors import InputError  # noqa: E402

app = typer.Typer(
    name="p2ag",
    help="Perception pipeline for robotic tomato harvesting: segment every tomato, classify its "
    "ripeness, locate it in 3D in the robot's frame, map the plant and decide which fruit to pick.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
train_app = typer.Typer(help="Train the models that p2ag ships (segmenter, ripeness classifier, pick model).", no_args_is_help=True)
eval_app = typer.Typer(help="Measure accuracy on annotated images or simulated plants, writing a JSON report.", no_args_is_help=True)
app.add_typer(train_app, name="train")
app.add_typer(eval_app, name="eval")


def _stderr(message: str) -> None:
    sys.stderr.write(message.rstrip("\n") + "\n")
    sys.stderr.flush()


# ----------------------------------------------------------------------------- run
@app.command()
def run(
    frames: Path = typer.Option(..., "--frames", help="Frame folder: camera.json, rgb/NAME.png|jpg and optionally depth/NAME.png (uint16 mm)."),
    out: Path = typer.Option(..., "--out", help="Output folder: NAME.json and NAME_overlay.png for every frame (created if needed)."),
    segmenter: str = typer.Option("auto", "--segmenter", help="Segmenter: 'yolact' (the shipped ONNX model), 'classical' (colour + watershed baseline), or 'auto' (yolact when its model is present, else classical)."),
    model: Optional[Path] = typer.Option(None, "--model", help="Segmenter model file (ONNX) instead of the shipped default; yolact only."),
    classifier: Optional[Path] = typer.Option(None, "--classifier", help="Ripeness classifier model file instead of the shipped default."),
    no_classifier: bool = typer.Option(False, "--no-classifier", help="Skip ripeness classification (no label fields in the JSON)."),
    threads: int = typer.Option(2, "--threads", min=1, help="CPU threads for the neural segmenter."),
    overlays: bool = typer.Option(True, "--overlays/--no-overlays", help="Write NAME_overlay.png beside each JSON."),
) -> None:
    """Segment, classify and measure every tomato in each frame of a frame folder."""
    from p2ag.pipeline import run_frame_folder

    run_frame_folder(frames, out, segmenter=segmenter, model_path=model, classifier_path=classifier,
                     classify=not no_classifier, threads=threads, overlays=overlays)


# ----------------------------------------------------------------------------- demo
@app.command()
def demo(
    out: Path = typer.Option(Path("out/demo"), "--out", help="Output folder for the demo's frames, results and pictures."),
    seed: int = typer.Option(0, "--seed", help="Seed of the built-in scene; the same seed gives the same output."),
) -> None:
    """Run the whole pipeline on a built-in scene and write its results and pictures."""
    from p2ag.demo import run_demo

    run_demo(out, seed=seed)


# ----------------------------------------------------------------------------- simulate
@app.command()
def simulate(
    out: Path = typer.Option(..., "--out", help="Output frame folder (camera.json, rgb/, depth/, masks/, ground_truth.json, annotations.json); must be new or empty unless --overwrite."),
    plants: int = typer.Option(..., "--plants", help="Number of procedural plants (at least 1)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the whole dataset; the same seed gives the same bytes."),
    viewpoints: str = typer.Option("quarter-sphere", "--viewpoints", help="'quarter-sphere' (left, centre, right, top around the plant centroid, as in the paper) or 'random' (random poses and distances, for training data)."),
    views_per_plant: Optional[int] = typer.Option(None, "--views-per-plant", help="Views per plant (default 4 for quarter-sphere, at most 4; 8 for random)."),
    depth: str = typer.Option("ideal", "--depth", help="Depth sensor: 'ideal' (exact), 'noisy' (ToF/structured-light model: noise ~ depth^2, holes at edges and dark surfaces) or 'stereo' (StereoSGBM on a 5 cm stereo pair)."),
    width: int = typer.Option(640, "--width", help="Image width in pixels."),
    height: int = typer.Option(480, "--height", help="Image height in pixels."),
    fov: float = typer.Option(58.0, "--fov", help="Vertical field of view of the wrist camera, degrees."),
    radius: float = typer.Option(0.4, "--radius", help="Quarter-sphere radius: camera distance from the plant centroid, metres."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace --out if it exists and is not empty."),
) -> None:
    """Render procedural tomato plants in a MuJoCo greenhouse from the robot's wrist camera: a frame folder with ground truth."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from p2ag.sim.dataset import write_dataset

    summary = write_dataset(out, plants, seed, viewpoints=viewpoints, views_per_plant=views_per_plant, depth=depth,
                            width=width, height=height, fov_deg=fov, radius=radius, overwrite=overwrite)
    _stderr(f"p2ag simulate: {summary.frames} frames, {summary.fruits} fruit, {summary.annotations} masks, "
            f"{summary.unreachable} unreachable viewpoint(s) -> {summary.out}")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``p2ag`` command."""
    try:
        app(args=argv, prog_name="p2ag")
    except InputError as exc:
        _stderr(f"p2ag: error: {exc}")
        sys.exit(2)
    except OSError as exc:  # unwritable output folder, full disk, ...
        _stderr(f"p2ag: error: {exc.filename or ''}: {exc.strerror or exc}".replace(": : ", ": "))
        sys.exit(2)
    except KeyboardInterrupt:
        _stderr("p2ag: interrupted")
        sys.exit(130)
    except Exception as exc:  # noqa: BLE001 - the user gets one line, developers set P2AG_DEBUG
        if os.environ.get("P2AG_DEBUG"):
            raise
        _stderr(f"p2ag: internal error: {type(exc).__name__}: {exc} (set P2AG_DEBUG=1 for a traceback)")
        sys.exit(1)


if __name__ == "__main__":
    main()
