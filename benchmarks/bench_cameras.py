"""Cameras at the edge of ``p2ag run``: lens distortion, depth in its own frame, RealSense playback speed.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_cameras.py [--plants 2] [--stream-frames 60]

1. Distortion: the synthetic sphere scene (640x480, exact truth) seen through plumb_bob k1 = -0.3,
   rational_polynomial and equidistant lenses, written as a bag with its CameraInfo and run
   through ``p2ag run --bag`` (classical segmenter): centroid distance to the same run on the ideal
   view, and with the lens ignored.
2. Registration: simulated plants (MuJoCo, ``p2ag.sim``), each quarter-sphere view rendered by a
   colour camera (640x480, 42 degrees, as a D435's colour) and, by moving the wrist 15 mm along x, by
   a depth camera of its own (640x480, 58 degrees). The pair is recorded as a librealsense .db3 with a
   software device (colour, raw depth, extrinsics) and played back with ``--realsense-align p2ag``
   and ``librealsense``; the renderer's own colour-camera depth is the reference. Fruit masks are the
   renderer's (so that only the depth differs); the 3D point of each fruit (depth at its centroid,
   eq. 1) is compared with the true surface point on the centroid's ray (p2ag.sim.truth.ray_depths).
3. Speed: registration and undistortion per 640x480 frame; ``p2ag run --realsense-file`` on a
   real-time recording of 640x480 simulated views at 30 frames/s (what it processed, dropped, and
   its frames per second), with the default segmenter and the classical one.

Writes the "Cameras: distortion, registration, RealSense" section of docs/RESULTS.md. No parameter
was tuned on these scenes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

import numpy as np  # noqa: E402

from p2ag.geometry.distortion import Lens, Undistorter, distort_image  # noqa: E402
from p2ag.geometry.registration import DepthRegistration  # noqa: E402
from p2ag.geometry.transforms import invert_transform, make_transform  # noqa: E402
from p2ag.types import CameraIntrinsics  # noqa: E402

COLOUR = CameraIntrinsics.from_fov(640, 480, math.radians(42.0))
DEPTH = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
T_COLOUR_DEPTH = make_transform(np.eye(3), (-0.015, 0.0, 0.0))  # the depth camera 15 mm to the colour's left
LENSES = {"plumb_bob k1=-0.3": Lens("plumb_bob", (-0.3, 0.0, 0.0, 0.0, 0.0)),
          "rational_polynomial": Lens("rational_polynomial", (-0.3, 0.05, 0.001, -0.001, 0.0, 0.02, 0.0, 0.0)),
          "equidistant": Lens("equidistant", (-0.05, 0.01, 0.0, 0.0))}


# ----------------------------------------------------------------------------- 1. distortion
def distortion_rows(tmp: Path) -> list[str]:
    from p2ag.io.rosbag import BagFrames
    from p2ag.pipeline import run_frames
    from p2ag.synthetic import example_scene

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.io.test_camera_edge import write_bag as write_test_bag  # the RealSense-driver layout of the tests

    frame, _, _ = example_scene(seed=3, width=640, height=480)

    def write_bag(path, rgb, depth, lens=None):
        return write_test_bag(path, rgb, depth, camera=frame.camera, lens=lens)
    run = dict(segmenter="classical", classify=False, overlays=False, log=lambda m: None)

    def centroids(bag: Path, name: str) -> np.ndarray:
        run_frames(BagFrames.open(bag), tmp / f"out_{name}", **run)
        return np.array([f["centroid_px"] for f in json.loads((tmp / f"out_{name}" / "000000.json").read_text())["fruits"]])

    ideal = centroids(write_bag(tmp / "ideal", frame.rgb, frame.depth_m), "ideal")
    rows = []
    for k, (name, lens) in enumerate(LENSES.items()):
        rgb_d, depth_d = distort_image(frame.rgb, frame.camera, lens), distort_image(frame.depth_m, frame.camera, lens, nearest=True)
        fixed = centroids(write_bag(tmp / f"d{k}", rgb_d, depth_d, lens=lens), f"d{k}")
        ignored = centroids(write_bag(tmp / f"i{k}", rgb_d, depth_d), f"i{k}")

        def dist(a):
            return np.array([np.min(np.linalg.norm(ideal - p, axis=1)) for p in a])

        e, i = dist(fixed), dist(ignored)
        rows.append(f"| {name} | {len(fixed)} / {len(ideal)} | {np.median(e):.3f} | {e.max():.3f} | {np.median(i):.2f} | {i.max():.2f} |")
    return rows


# ----------------------------------------------------------------------------- 2. registration (MuJoCo)
def simulated_pairs(plants: int):
    """(colour render, raw depth of the depth camera, actual T_colour_depth, fruits) per reachable view."""
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    for seed in range(plants):
        plant = generate_plant(seed)
        with SimWorld(plant, scene_seed=seed, max_size=(640, 480)) as world:
            for vp in quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.4):
                res = world.move_camera_to(vp.T_base_cam)
                if not res.ok:
                    continue
                colour = world.render(COLOUR, "ideal")
                res_d = world.move_camera_to(colour.T_base_cam @ T_COLOUR_DEPTH)
                if not res_d.ok:
                    continue
                depth = world.render(DEPTH, "ideal")
                T = invert_transform(colour.T_base_cam) @ depth.T_base_cam  # the transform the arm reached
                yield colour, depth.depth_m, T, plant.fruits


def registration_rows(tmp: Path, plants: int) -> tuple[list[str], dict]:
    from p2ag.geometry.measure import measure
    from p2ag.io.realsense import RealSenseSource, write_recording
    from p2ag.sim.truth import ray_depths
    from p2ag.types import Instances

    errors: dict[str, list[float]] = {"renderer-aligned": [], "p2ag": [], "librealsense": []}
    views = 0
    for colour, depth_raw, T, fruits in simulated_pairs(plants):
        views += 1
        rec = write_recording(tmp / f"view{views}.db3", [(colour.rgb, depth_raw)] * 3, COLOUR, DEPTH, T, pace=False)
        depths = {"renderer-aligned": colour.depth_m}
        for align in ("p2ag", "librealsense"):
            src = RealSenseSource.open_file(rec, align=align, all_frames=True)
            depths[align] = [f for f, _ in src.frames()][-1].depth_m
            src.close()
        ids = colour.instance_ids
        by_id = {f.id: f for f in fruits}
        present = [i for i in np.unique(ids) if i and i in by_id and (ids == i).sum() >= 200]
        if not present:
            continue
        masks = np.stack([ids == i for i in present])
        boxes = np.zeros((len(present), 4), np.float32)
        inst = Instances(masks, boxes, np.ones(len(present), np.float32))
        for name, d in depths.items():
            for obs, fid in zip(measure(inst, d, COLOUR), present):
                if obs.xyz_camera_m is None:
                    continue
                z_true = ray_depths(by_id[fid], colour.T_base_cam, COLOUR, obs.centroid_px[None])[0]
                if z_true <= 0:
                    continue
                u, v = obs.centroid_px
                true = z_true * np.array([(u - COLOUR.cx) / COLOUR.fx, (v - COLOUR.cy) / COLOUR.fy, 1.0])
                errors[name].append(float(np.linalg.norm(obs.xyz_camera_m - true)))
    rows = [f"| {name} | {len(e)} | {np.median(e) * 1000:.2f} | {np.percentile(e, 90) * 1000:.2f} |" for name, e in errors.items()]
    return rows, {"views": views, "median_mm": {k: float(np.median(v) * 1000) for k, v in errors.items()}}


# ----------------------------------------------------------------------------- 3. speed
def speed_rows(tmp: Path, stream_frames: int) -> list[str]:
    from p2ag.io.realsense import write_recording
    from p2ag.commands.run import run_realsense

    rng = np.random.default_rng(0)
    z = rng.uniform(0.3, 1.0, (480, 640)).astype(np.float32)
    reg = DepthRegistration(DEPTH, COLOUR, T_COLOUR_DEPTH)
    und = Undistorter(COLOUR, LENSES["plumb_bob k1=-0.3"])
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)

    def ms(fn, n=10):
        """Median wall and CPU milliseconds of one call (CPU time: what it costs an idle core)."""
        fn()
        wall, cpu = [], []
        for _ in range(n):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        return f"{np.median(wall) * 1000:.1f} | {np.median(cpu) * 1000:.1f}"

    rows = [f"| p2ag registration (depth 640x480 -> colour 640x480) | {ms(lambda: reg.register(z))} |",
            f"| undistortion (colour + depth remap) | {ms(lambda: (und.colour(rgb), und.depth(z)))} |"]
    pairs = list(simulated_pairs(1))
    frames = [(pairs[i % len(pairs)][0].rgb, pairs[i % len(pairs)][1]) for i in range(stream_frames)]
    rec = write_recording(tmp / "stream.db3", frames, COLOUR, DEPTH, pairs[0][2], fps=30)
    stream = []
    for label, kw in (("default (auto segmenter + classifier), overlays", dict(segmenter="auto")),
                      ("default, --no-overlays", dict(segmenter="auto", overlays=False)),
                      ("classical segmenter, --no-classifier --no-overlays", dict(segmenter="classical", classify=False, overlays=False))):
        for align in ("librealsense", "p2ag"):
            out = tmp / f"stream_{len(stream)}"
            c0 = _cpu_s()
            s = run_realsense(out, file=rec, align=align, log=lambda m: None, **kw)
            cpu = (_cpu_s() - c0) / max(s.processed, 1)
            stream.append(f"| {label} | {align} | {s.received} | {s.processed} | {s.dropped} | {s.fps:.1f} | {cpu * 1000:.0f} |")
    return rows, stream


def _cpu_s() -> float:
    """CPU seconds this process used so far, all its threads (librealsense's and ONNX Runtime's too)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=2)
    ap.add_argument("--stream-frames", type=int, default=60)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_cameras_"))
    try:
        t0 = time.time()
        (tmp / "dist").mkdir()
        dist = distortion_rows(tmp / "dist")
        print("distortion", *dist, sep="\n", flush=True)
        reg, reg_info = registration_rows(tmp, args.plants)
        print("registration", *reg, sep="\n", flush=True)
        speed, stream = speed_rows(tmp, args.stream_frames)
        print("speed", *speed, *stream, sep="\n", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    med = reg_info["median_mm"]
    body = f"""{machine_line()} (2 CPU cores, shared with other jobs.) `benchmarks/bench_cameras.py --plants {args.plants} --stream-frames {args.stream_frames}`, {time.time() - t0:.0f} s. Simulated scenes only; nothing was tuned on them.

**Lens distortion** (`p2ag run --bag`, CameraInfo `distortion_model` + `D`; the synthetic 640x480 sphere scene, classical segmenter): distance of each fruit's centroid to the same run on the ideal (undistorted) view, pixels.

| lens | fruit found | median | max | lens ignored: median | max |
| --- | --- | --- | --- | --- | --- |
{chr(10).join(dist)}

**Depth in its own frame** ({reg_info['views']} simulated views of {args.plants} plants, MuJoCo; colour 640x480 at 42 degrees, depth camera 640x480 at 58 degrees, 15 mm apart; recorded as a librealsense .db3 by a software device and played back with `--realsense-align`): distance of each fruit's 3D point (the renderer's masks, depth at the centroid) to the true surface point on the centroid's ray, mm.

| depth | fruit | median | 90th percentile |
| --- | --- | --- | --- |
{chr(10).join(reg)}

p2ag's registration is {abs(med['p2ag'] - med['renderer-aligned']):.2f} mm from the renderer-aligned median (target: within 1 mm), librealsense's align {abs(med['librealsense'] - med['renderer-aligned']):.2f} mm.

**Speed** (one 640x480 frame, median of 10; CPU time is what a step would take on an idle core, since
these two cores run many jobs at once; load average during the run: {os.getloadavg()[0]:.1f}):

| step | wall ms | CPU ms |
| --- | --- | --- |
{chr(10).join(speed)}

`p2ag run --realsense-file` on a {args.stream_frames}-frame recording of simulated 640x480 views at 30 frames/s, played back in real time (frames p2ag could not keep up with are dropped and counted):

| run | align | received | processed | dropped | processed frames/s | CPU ms per processed frame (all threads) |
| --- | --- | --- | --- | --- | --- | --- |
{chr(10).join(stream)}
"""
    update_section("Cameras: distortion, registration, RealSense", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
