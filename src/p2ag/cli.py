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
    depth: str = typer.Option("ideal", "--depth", help="Depth sensor of the simulated camera: ideal, noisy or stereo."),
    perception: str = typer.Option("auto", "--perception", help="'pipeline' (default segmenter + classifier), 'gt' (the renderer's masks and true labels) or 'auto' (pipeline once the YOLACT model and the classifier are shipped, else gt)."),
) -> None:
    """Run the whole pipeline on a simulated plant: four views, map, plan and harvest; writes results and pictures."""
    from p2ag.demo import run_demo

    run_demo(out, seed=seed, depth_mode=_depth_mode(depth), perception=perception)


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
    camera_effects: bool = typer.Option(True, "--camera-effects/--no-camera-effects", help="Add exposure and white-balance error, occasional blur and sensor noise to the RGB images (the ground truth is unaffected)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace --out if it exists and is not empty."),
) -> None:
    """Render procedural tomato plants in a MuJoCo greenhouse from the robot's wrist camera: a frame folder with ground truth."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from p2ag.sim.dataset import write_dataset

    summary = write_dataset(out, plants, seed, viewpoints=viewpoints, views_per_plant=views_per_plant, depth=depth,
                            width=width, height=height, fov_deg=fov, radius=radius, camera_effects=camera_effects,
                            overwrite=overwrite)
    _stderr(f"p2ag simulate: {summary.frames} frames, {summary.fruits} fruit, {summary.annotations} masks, "
            f"{summary.unreachable} unreachable viewpoint(s) -> {summary.out}")


# ----------------------------------------------------------------------------- pick / harvest / bench
_PERCEPTION_HELP = ("'pipeline' (the default segmenter + ripeness classifier, as `p2ag run`) or 'gt' (the renderer's "
                    "own masks and the true labels: isolates mapping and decision errors from perception errors).")


@train_app.command("pick")
def train_pick(
    out: Path = typer.Option(Path("models"), "--out", help="Folder for pick_paper.json, pick_extended.json and pick_MODEL_CARD.md."),
    plants: int = typer.Option(60, "--plants", help="Number of simulated training plants (at least 4)."),
    seed: int = typer.Option(1000, "--seed", help="First plant seed (keep it away from the evaluation seeds 0..)."),
    perception: str = typer.Option("gt", "--perception", help=_PERCEPTION_HELP + " Comma-separated to mix them: "
                                   "'pipeline,gt' gives each a full round of depth modes in turn, so one model serves both."),
    depth: str = typer.Option("ideal,stereo", "--depth", help="Comma-separated depth modes, used in turn across plants: ideal, noisy, stereo."),
) -> None:
    """Train the pick models (the paper's three features and the extended map features) on simulated plants."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from p2ag.decision.train import run_train_pick

    modes = _depth_modes(depth)
    kinds = [p.strip() for p in perception.split(",") if p.strip()]
    bad = [p for p in kinds if p not in ("pipeline", "gt")]
    if not kinds or bad or len(set(kinds)) != len(kinds):
        raise InputError(f"--perception must be 'pipeline', 'gt' or both comma-separated, got {perception!r}")
    rep = run_train_pick(plants, seed, out, perception=kinds, depth_modes=modes)
    acc = {k: "n/a" if rep[k]["accuracy"] is None else f"{rep[k]['accuracy']:.3f}" for k in ("paper", "extended")}
    _stderr(f"p2ag train pick: {rep['candidates']} candidate fruit on {rep['plants']} plants; held-out accuracy paper "
            f"{acc['paper']}, extended {acc['extended']}; default {rep['default']} -> {out}")


@train_app.command("segmenter")
def train_segmenter(
    train: list[str] = typer.Option(..., "--train", help="Training data COCO_JSON:IMAGE_DIR, repeatable; append ':train' or ':val' to keep only that split of the Laboro photos (p2ag.io.splits.laboro_split), and '*N' to repeat a set N times per epoch."),
    val: Optional[str] = typer.Option(None, "--val", help="Validation data COCO_JSON:IMAGE_DIR[:train|:val]; its mask AP is logged as training goes."),
    backbone: str = typer.Option("slim", "--backbone", help="Backbone: 'slim' (CPU-sized, slim heads), 'resnet18', or 'resnet50' (the paper's, meant for 550 px)."),
    size: int = typer.Option(384, "--size", help="Network input size in pixels (square; images are stretched to it)."),
    out: Path = typer.Option(..., "--out", help="Run folder: last.pt, best.pt (best validation mask AP) and log.jsonl."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/last.pt (model, optimiser, schedule and time spent)."),
    init: Optional[Path] = typer.Option(None, "--init", help="Start from the weights of this checkpoint (e.g. pretrained on simulated plants) with a fresh schedule."),
    classes: str = typer.Option("tomato", "--classes", help="'tomato' (one class-agnostic class) or 'ripeness' (ripe, half_ripe, unripe, rotten)."),
    iters: int = typer.Option(20000, "--iters", help="Maximum number of iterations."),
    minutes: Optional[float] = typer.Option(None, "--minutes", help="Time budget in minutes: the learning-rate schedule ends when it is spent."),
    batch: int = typer.Option(8, "--batch", help="Images per iteration."),
    lr: float = typer.Option(2e-3, "--lr", help="Peak learning rate (AdamW), after a linear warm-up."),
    seed: int = typer.Option(0, "--seed", help="Seed of initialisation, shuffling and augmentation."),
    threads: int = typer.Option(2, "--threads", min=1, help="Torch CPU threads."),
    eval_minutes: float = typer.Option(10.0, "--eval-minutes", help="Minutes between validation runs."),
    checkpoint_minutes: float = typer.Option(4.0, "--checkpoint-minutes", help="Minutes between checkpoints (OUT/last.pt)."),
) -> None:
    """Train the YOLACT segmenter (CPU here; CUDA when a GPU is present)."""
    from p2ag.segmentation.yolact.train import run_train_cli

    run_train_cli(train, val, backbone=backbone, size=size, out=out, resume=resume, init=init, classes=classes, iters=iters,
                  minutes=minutes, batch=batch, lr=lr, seed=seed, threads=threads, eval_minutes=eval_minutes,
                  checkpoint_minutes=checkpoint_minutes)



_CLASS_MAP_HELP = ('JSON {"dataset name": "ripe"|"half_ripe"|"unripe"|"rotten"|null} (null: skip and count); built in: '
                   'Laboro *_fully_ripened/*_half_ripened/*_green, red/green, and our own four names.')
_OK_NG_HELP = "Map the tomato-ok-ng classes OK -> ripe (sound) and NG -> rotten (damaged)."


@train_app.command("classifier")
def train_classifier(
    data: list[str] = typer.Option([], "--data", help="Training data COCO_JSON:IMAGE_DIR (masks or boxes), repeatable; --split selects its photos."),
    data_whole: list[str] = typer.Option([], "--data-whole", help="Training data COCO_JSON:IMAGE_DIR used whole whatever --split says (train-only sets such as laboro extra-640), repeatable."),
    model: str = typer.Option("lr", "--model", help="Classifier: 'lr' (logistic regression, the default), 'svm' (RBF) or 'knn'."),
    features: str = typer.Option("colour_texture", "--features", help="Feature set: 'colour_texture' (colour statistics plus texture in the mask), 'colour' (HSV/Lab statistics only) or 'raw16'/'raw24'/'raw32' (the paper's downsized masked crop)."),
    split: str = typer.Option("train", "--split", help="'train' (the project's fixed train split: laboro_split / okng_split), 'val', or 'all' photos."),
    class_map: Optional[Path] = typer.Option(None, "--class-map", help=_CLASS_MAP_HELP),
    ok_ng: bool = typer.Option(False, "--ok-ng", help=_OK_NG_HELP),
    out: Path = typer.Option(..., "--out", help="Model file to write (.npz)."),
    seed: int = typer.Option(0, "--seed", help="Seed (SVM's Platt folds, kNN's sample)."),
    c: Optional[float] = typer.Option(None, "--C", help="Inverse regularisation strength for lr/svm (defaults: lr 1, svm 10; see p2ag.classification.train)."),
    k: Optional[int] = typer.Option(None, "--k", help="Neighbours for knn (default 7)."),
    two_stage: bool = typer.Option(False, "--two-stage", help="Two models instead of one four-class model: a rotten-vs-sound gate trained on every crop, and ripeness trained on the sound crops that are not OK/NG (needs rotten crops)."),
    white_balance: str = typer.Option("none", "--white-balance", help="Per-image white balance before the features, stored in the model and applied at predict time: none, grey_world, shades_of_grey, white_patch or leaf (p2ag.colour; the light is estimated outside the fruit). The shipped models use shades_of_grey."),
    illuminant_copies: int = typer.Option(0, "--illuminant-copies", help="Also train on N copies of every photo under random lights (colour casts incl. LED grow lights, exposure, gamma; p2ag.colour.random_illuminant)."),
    calibrate: list[str] = typer.Option([], "--calibrate", help="Adapt an LR model to your own labelled photos COCO_JSON:IMAGE_DIR (every photo used; a few dozen crops will do), repeatable; no --data then. See the README."),
    init: Optional[Path] = typer.Option(None, "--init", help="With --calibrate: the LR model to adapt (default: the shipped models/ripeness_lr.npz)."),
    calibrate_strength: float = typer.Option(0.3, "--calibrate-strength", help="With --calibrate: pull towards the starting model's coefficients (smaller trusts your crops more; 0.3 did best with 24-48 crops of a new camera, README)."),
) -> None:
    """Train a ripeness classifier (LR, SVM or kNN) on crops from annotated photos, or adapt one to your own (--calibrate)."""
    from p2ag.classification.commands import run_train_classifier

    rep = run_train_classifier(data, data_whole, out, kind=model, feature_set=features, split=split, class_map=class_map,
                               ok_ng=ok_ng, seed=seed, C=c, k=k, two_stage=two_stage, white_balance=white_balance,
                               illuminant_copies=illuminant_copies, calibrate=calibrate, init=init,
                               strength=calibrate_strength)
    _stderr(f"p2ag train classifier: {rep['name']} on {rep['crops']} crops {rep['counts']}, {rep['bytes']} bytes -> {out}")

def _depth_modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in modes if m not in ("ideal", "noisy", "stereo")]
    if not modes or bad:
        raise InputError(f"--depth must name ideal, noisy or stereo, got {text!r}")
    return modes


def _depth_mode(text: str) -> str:
    """The one depth mode of a command that renders with a single sensor."""
    modes = _depth_modes(text)
    if len(modes) != 1:
        raise InputError(f"--depth takes one mode (ideal, noisy or stereo), got {text!r}")
    return modes[0]


@eval_app.command("harvest")
def eval_harvest(
    out: Path = typer.Option(..., "--out", help="Report file (JSON): map, pick-model, harvest and cycle-time metrics, and the direct baseline."),
    plants: int = typer.Option(20, "--plants", help="Number of simulated plants (at least 1)."),
    seed: int = typer.Option(0, "--seed", help="First plant seed; plants are seed, seed+1, ..."),
    depth: str = typer.Option("ideal", "--depth", help="Depth sensor: ideal, noisy or stereo."),
    perception: str = typer.Option("pipeline", "--perception", help=_PERCEPTION_HELP),
    pick_model: str = typer.Option("default", "--pick-model", help="'default' (the better shipped model), 'paper', 'extended', or a pick-model JSON file."),
    baseline: bool = typer.Option(True, "--baseline/--no-baseline", help="Also run the direct baseline (one look from the centre, nearest fruit labelled ripe)."),
) -> None:
    """Harvest simulated plants end to end (four views, map, decide, pick) and measure it."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from p2ag.evaluation.harvest import run_eval_harvest

    if plants < 1:
        raise InputError(f"--plants must be at least 1, got {plants}")
    mode = _depth_mode(depth)
    if perception not in ("pipeline", "gt"):
        raise InputError(f"--perception must be 'pipeline' or 'gt', got {perception!r}")
    rep = run_eval_harvest(out, plants, seed, mode, perception, pick_model, baseline)
    h = rep["harvest"]
    _stderr(f"p2ag eval harvest: {rep['plants']} plants, {h['picked_ripe_reachable']}/{rep['ripe_reachable']} ripe reachable fruit "
            f"picked ({h['successes']} successes in {h['attempts']} attempts) -> {out}")


_ILLUMINANT_HELP = ("Colour cast applied to every image before inference (robustness check): none, warm_3000k, cool_7500k, "
                    "green_canopy, dim, led_pink or led_purple (p2ag.colour.ILLUMINANTS).")


@eval_app.command("segmentation")
def eval_segmentation(
    images: Path = typer.Option(..., "--images", help="Folder of the images named in the annotation file."),
    annotations: Path = typer.Option(..., "--annotations", help="COCO JSON with instance masks (polygons or RLE) or boxes only (then mask metrics are null)."),
    out: Path = typer.Option(..., "--out", help="Report file (JSON): images, instances, agnostic and ripeness COCO AP, ms_per_image, segmenter."),
    segmenter: str = typer.Option("yolact", "--segmenter", help="'yolact' (ONNX model) or 'classical' (the baseline)."),
    model: Optional[Path] = typer.Option(None, "--model", help="YOLACT ONNX model instead of the shipped models/yolact_tomato.onnx."),
    class_map: Optional[Path] = typer.Option(None, "--class-map", help='JSON {"dataset name": "ripe"|"half_ripe"|"unripe"|"rotten"|null} for the ripeness block (built in: Laboro names, red/green).'),
    split: str = typer.Option("all", "--split", help="'val' or 'train' keeps only that split of the Laboro photos (p2ag.io.splits.laboro_split); 'all' keeps every image."),
    threads: int = typer.Option(2, "--threads", min=1, help="CPU threads for the neural segmenter."),
    classifier: Optional[Path] = typer.Option(None, "--classifier", help="Ripeness classifier for the ripeness block instead of the shipped default (a YOLACT model with the ripeness classes is otherwise scored on its own labels)."),
    max_images: Optional[int] = typer.Option(None, "--max-images", min=1, help="Evaluate only the first N (selected) images."),
    illuminant: str = typer.Option("none", "--illuminant", help=_ILLUMINANT_HELP),
) -> None:
    """COCO mask and box AP of a segmenter on annotated images (class-agnostic, and by ripeness)."""
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    rep = evaluate_segmentation(images, annotations, out, segmenter=segmenter, model=model, class_map=class_map,
                                split=None if split == "all" else split, threads=threads, classifier=classifier,
                                max_images=max_images, illuminant=illuminant)
    a = rep["agnostic"]
    _stderr(f"p2ag eval segmentation: {rep['segmenter']} on {rep['images']} images: mask AP {a['mask_ap']} AP50 {a['mask_ap50']}, "
            f"box AP50 {a['box_ap50']}, {rep['ms_per_image']} ms/image -> {out}")



@eval_app.command("classification")
def eval_classification(
    images: Path = typer.Option(..., "--images", help="Folder of the images named in the annotation file."),
    annotations: Path = typer.Option(..., "--annotations", help="COCO JSON; crops come from the ground-truth masks (polygons/RLE) or boxes."),
    out: Path = typer.Option(..., "--out", help="Report file (JSON): crops, and per model accuracy, macro_f1, per_class, confusion, labels, model_bytes, us_per_crop."),
    model: str = typer.Option("all", "--model", help="'lr', 'svm', 'knn' (the shipped models in models/), 'all' (all three) or a model file (.npz)."),
    class_map: Optional[Path] = typer.Option(None, "--class-map", help=_CLASS_MAP_HELP),
    ok_ng: bool = typer.Option(False, "--ok-ng", help=_OK_NG_HELP),
    split: str = typer.Option("all", "--split", help="'val' or 'train' keeps that split of the photos (laboro_split, or okng_split for OK/NG files); 'all' keeps every image."),
    illuminant: str = typer.Option("none", "--illuminant", help=_ILLUMINANT_HELP),
) -> None:
    """Accuracy of ripeness classifiers on ground-truth crops of annotated images."""
    from p2ag.classification.commands import run_eval_classification

    rep = run_eval_classification(images, annotations, out, model=model, split=split, class_map=class_map, ok_ng=ok_ng,
                                  illuminant=illuminant)
    accs = ", ".join(f"{k} {v['accuracy']}" for k, v in rep["models"].items())
    _stderr(f"p2ag eval classification: {rep['crops']} crops ({rep['skipped']} skipped), accuracy {accs} -> {out}")

@app.command()
def bench(
    out: Path = typer.Option(Path("out/bench_cycle.json"), "--out", help="Report file (JSON): median milliseconds per stage and per four-view cycle."),
    plants: int = typer.Option(3, "--plants", help="Simulated plants whose four views are rendered once and saved, then timed."),
    repeats: int = typer.Option(5, "--repeats", help="Timed repetitions of each plant's four-view cycle."),
    seed: int = typer.Option(0, "--seed", help="First plant seed."),
    depth: str = typer.Option("ideal", "--depth", help="Depth sensor of the saved frames: ideal, noisy or stereo."),
    threads: int = typer.Option(2, "--threads", min=1, help="CPU threads for the neural segmenter."),
) -> None:
    """Time the perception cycle per stage (segmentation, classification, measurement, fusion, decision) on saved simulated frames."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from p2ag.evaluation.harvest import run_bench

    mode = _depth_mode(depth)
    if plants < 1 or repeats < 1:
        raise InputError("--plants and --repeats must be at least 1")
    rep = run_bench(out, plants, repeats, seed, mode, threads)
    _stderr(f"p2ag bench: four-view cycle {rep['cycle_ms_median']:.0f} ms median ({rep['segmenter']}) -> {out}")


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
