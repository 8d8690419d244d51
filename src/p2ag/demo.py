"""``p2ag demo``: the pipeline end to end on a built-in scene.

This first version draws its own RGB-D example (ray-cast spheres, :mod:`p2ag.synthetic`),
writes it as a frame folder and runs ``p2ag run`` on it; the simulated-plant demo replaces it.
"""

from __future__ import annotations

from pathlib import Path

from p2ag.io.frames import FrameFolderWriter
from p2ag.pipeline import run_frame_folder
from p2ag.synthetic import example_scene


def run_demo(out: Path, seed: int = 0) -> None:
    out = Path(out)
    frame, spheres, _ = example_scene(seed)
    writer = FrameFolderWriter(out / "frames", frame.camera)
    writer.add("example", frame.rgb, frame.depth_m, frame.T_base_cam)
    writer.close()
    results = run_frame_folder(out / "frames", out / "results", segmenter="auto")
    for obs in results[0].observations:
        xyz = obs.xyz_base_m
        print(f"fruit {obs.id}: {obs.label or '-'} at base ({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f}) m, width {obs.width_m * 1000:.0f} mm")
    print(f"{len(spheres)} fruit in the scene; overlay: {out / 'results' / 'example_overlay.png'}")
