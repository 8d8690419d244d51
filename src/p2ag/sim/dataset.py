"""Write simulated plants as a frame folder (what ``p2ag simulate`` does).

::

    DIR/camera.json        intrinsics, each frame's T_base_cam, depth_mode (frame-folder format)
    DIR/rgb/NAME.png       RGB image (left camera in stereo mode)
    DIR/rgb_right/NAME.png right image of the stereo pair (stereo mode only)
    DIR/depth/NAME.png     uint16 depth in mm (0 = no reading), after the chosen sensor model
    DIR/masks/NAME.png     uint16 fruit id per pixel (0 = none); ids are unique in the folder
    DIR/ground_truth.json  every fruit (id, class, variety, center_base_m, radii_m,
                           R_base_fruit, truss, peduncle_attach_base_m, maturity, coloured_share,
                           usda_stage, and per view of its
                           plant: visible_fraction, bbox_xyxy, area_px, center_px, center_visible), plants,
                           views and the viewpoints the arm could not reach
    DIR/annotations.json   COCO instances (RLE masks) over all frames, categories = the four
                           classes, iscrowd 0

Frames are named ``p{plant:03d}_{viewpoint}`` (``left``, ``centre``, ``right``, ``top``, or
``rand00``...). The folder is written beside the target under a temporary name and renamed at
the end, so a failed run leaves nothing half-written. The same seed gives the same bytes.
"""

from __future__ import annotations

import math
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from p2ag.choices import DATASET_VIEWPOINTS, LABELS
from p2ag.errors import InputError
from p2ag.io.jsonfile import read_json

MAX_SIZE = 4096


@dataclass
class DatasetSummary:
    out: Path
    plants: int
    frames: int
    fruits: int
    unreachable: int
    annotations: int


def _r(x, nd: int = 6):
    """Round floats (nested lists/arrays) for stable, compact JSON."""
    a = np.asarray(x, dtype=np.float64)
    return np.round(a, nd).tolist()


def check_arguments(out: Path, plants: int, views_per_plant: int | None, viewpoints: str, depth: str, width: int, height: int, fov_deg: float, radius: float) -> None:
    from p2ag.sim.scene import DEPTH_MODES

    if plants < 1:
        raise InputError(f"must be at least 1, got {plants}", option="plants")
    if viewpoints not in DATASET_VIEWPOINTS:
        raise InputError(f"must be one of {', '.join(DATASET_VIEWPOINTS)}, got {viewpoints!r}", option="viewpoints")
    if views_per_plant is not None:
        if views_per_plant < 1:
            raise InputError(f"must be at least 1, got {views_per_plant}", option="views_per_plant")
        if viewpoints == "quarter-sphere" and views_per_plant > 4:
            raise InputError(f"the quarter sphere has 4 viewpoints (left, centre, right, top), got {views_per_plant}; use `viewpoints` random for more", option="views_per_plant", mentions=("viewpoints",))
    if depth not in DEPTH_MODES:
        raise InputError(f"must be one of {', '.join(DEPTH_MODES)}, got {depth!r}", option="depth")
    for name, v in (("width", width), ("height", height)):
        if not (16 <= v <= MAX_SIZE):
            raise InputError(f"must be between 16 and {MAX_SIZE} pixels, got {v}", option=name)
    if not (10.0 <= fov_deg <= 120.0):
        raise InputError(f"must be between 10 and 120 degrees, got {fov_deg}", option="fov_deg")
    if not (0.15 <= radius <= 1.0):
        raise InputError(f"must be between 0.15 and 1.0 m, got {radius}", option="radius")
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", out)


def _coco_rle(mask: np.ndarray) -> dict:
    from pycocotools import mask as mask_utils

    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def write_dataset(
    out: str | Path,
    plants: int,
    seed: int,
    viewpoints: str = "quarter-sphere",
    views_per_plant: int | None = None,
    depth: str = "ideal",
    width: int = 640,
    height: int = 480,
    fov_deg: float = 58.0,
    radius: float = 0.4,
    neighbours: bool = True,
    camera_effects: bool = True,
    overwrite: bool = False,
    progress: bool = True,
    light_colours: bool = False,
    foliage: str = "normal",
) -> DatasetSummary:
    """Simulate ``plants`` plants from ``seed`` and write them as a frame folder at ``out``.
    ``light_colours`` lights each plant's scene with a random colour and intensity (see
    :data:`p2ag.sim.build.LIGHT_COLOURS`); off, the output is as without the option."""
    out = Path(out)
    check_arguments(out, plants, views_per_plant, viewpoints, depth, width, height, fov_deg, radius)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise InputError("already exists and is not empty; choose a new folder or pass `overwrite`", out, mentions=("overwrite",))
    parent = out.absolute().parent
    if not parent.is_dir():
        raise InputError("parent folder does not exist", parent)
    remove_stale_temporaries(parent, out.name)
    tmp = parent / f"{_temp_prefix(out.name, 'tmp')}{os.getpid()}-{uuid.uuid4().hex[:6]}"
    try:
        tmp.mkdir()
    except OSError as exc:
        raise InputError(f"cannot create the output folder here: {exc.strerror or exc}", parent) from None
    try:
        summary = _write(tmp, plants, seed, viewpoints, views_per_plant, depth, width, height, fov_deg, radius, neighbours,
                         camera_effects, progress, light_colours, foliage)
        if out.is_dir() and any(out.iterdir()) and not overwrite:  # another simulate finished meanwhile
            raise InputError("was written by another run while this one rendered; choose a new folder or pass `overwrite`", out, mentions=("overwrite",))
        if out.exists():
            old = parent / f"{_temp_prefix(out.name, 'old')}{os.getpid()}-{uuid.uuid4().hex[:6]}"
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    summary.out = out
    return summary


def write_dataset_bag(bag: str | Path, plants: int, seed: int, out: str | Path | None = None, **kwargs) -> DatasetSummary:
    """``p2ag simulate --bag``: the simulated plants as a ROS 2 bag (MCAP) recorded the RealSense way.

    Views are in the order they were taken. The frames are rendered as by :func:`write_dataset` (into ``out`` when given, else a temporary
    folder beside the bag) and written with :func:`p2ag.io.rosbag_write.write_frame_folder_bag`: one
    view a second on ``/camera/color/image_raw`` (rgb8), ``/camera/aligned_depth_to_color/image_raw``
    (16UC1 mm), ``/camera/color/camera_info``, and the arm's ``base_link -> camera_link`` on ``/tf``
    with ``camera_link -> camera_color_optical_frame`` on ``/tf_static``.
    """
    from p2ag.io.rosbag_write import check_new_bag_path, write_frame_folder_bag

    bag = Path(bag)
    check_new_bag_path(bag, "bag")
    if out is not None:
        summary = write_dataset(out, plants, seed, **kwargs)
        write_frame_folder_bag(out, bag, names=list(load_ground_truth(out)["views"]))  # in the order they were taken
        return summary
    tmp = bag.absolute().parent / f".{bag.name}.frames-{uuid.uuid4().hex[:8]}"
    try:
        summary = write_dataset(tmp, plants, seed, **kwargs)
        write_frame_folder_bag(tmp, bag, names=list(load_ground_truth(tmp)["views"]))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary.out = bag
    return summary


def _temp_prefix(name: str, kind: str) -> str:
    """Hidden name of the temporary folder beside OUT (kept short whatever OUT's name)."""
    return f".{name[:64]}.{kind}-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def remove_stale_temporaries(parent: Path, name: str) -> list[Path]:
    """Remove the temporary folders of earlier ``simulate`` runs into ``parent/name`` whose process
    is gone (killed with SIGKILL, or the machine stopped); returns what was removed."""
    removed = []
    for kind in ("tmp", "old"):
        prefix = _temp_prefix(name, kind)
        try:
            entries = [p for p in parent.iterdir() if p.name.startswith(prefix)]
        except OSError:
            return removed
        for p in entries:
            pid_text = p.name[len(prefix):].split("-", 1)[0]
            if pid_text.isdigit() and not _pid_alive(int(pid_text)) and p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


def plant_seeds(seed: int, index: int) -> tuple[int, int, int]:
    """(plant seed, scene seed, view seed) of plant ``index`` in a dataset of seed ``seed``."""
    s = np.random.SeedSequence([int(seed), int(index), 0xDA7A]).generate_state(3)
    return int(s[0]), int(s[1]), int(s[2])


def _write(root: Path, n_plants: int, seed: int, viewpoints: str, views_per_plant: int | None, depth: str,
           width: int, height: int, fov_deg: float, radius: float, neighbours: bool, camera_effects: bool,
           progress: bool, light_colours: bool = False, foliage: str = "normal") -> DatasetSummary:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from p2ag.io.atomic import write_image, write_json
    from p2ag.decision.grasp import grasp_config_to_json
    from p2ag.io.frames import FrameFolderWriter
    from p2ag.sim.config import sim_grasp_config
    from p2ag.mapping.viewpoints import QUARTER_SPHERE_NAMES, quarter_sphere_viewpoints, random_viewpoints
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import STEREO_BASELINE_M, SimWorld
    from p2ag.sim.truth import view_truth
    from p2ag.types import CameraIntrinsics

    camera = CameraIntrinsics.from_fov(width, height, math.radians(fov_deg))
    k = views_per_plant if views_per_plant is not None else (4 if viewpoints == "quarter-sphere" else 8)
    writer = FrameFolderWriter(root, camera, write_depth=True)
    (root / "masks").mkdir()
    if depth == "stereo":
        (root / "rgb_right").mkdir()
    categories = [{"id": i + 1, "name": c, "supercategory": "tomato"} for i, c in enumerate(LABELS)]
    cat_id = {c["name"]: c["id"] for c in categories}
    coco_images: list[dict] = []
    coco_anns: list[dict] = []
    gt_plants: list[dict] = []
    gt_views: dict[str, dict] = {}
    gt_fruits: list[dict] = []
    unreachable: list[dict] = []
    next_fruit_id = 1
    with Progress(TextColumn("[bold]simulate[/bold] {task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  disable=not progress, transient=False) as bar:
        task = bar.add_task("views", total=n_plants * k)
        for pi in range(n_plants):
            plant_seed, scene_seed, view_seed = plant_seeds(seed, pi)
            plant = generate_plant(plant_seed, first_fruit_id=next_fruit_id, foliage=foliage)
            if next_fruit_id + len(plant.fruits) > 65535:
                raise InputError(f"{n_plants}: more than 65535 fruit do not fit the uint16 masks; write fewer plants per folder", option="plants")
            next_fruit_id += len(plant.fruits)
            view_rng = np.random.default_rng(view_seed)
            world = SimWorld(plant, scene_seed, neighbours=neighbours, max_size=(width, height), light_colours=light_colours)
            try:
                centroid = plant.centroid_base_m
                if viewpoints == "quarter-sphere":
                    candidates = quarter_sphere_viewpoints(centroid, radius=radius)[:k]
                    names = list(QUARTER_SPHERE_NAMES[:k])
                else:
                    candidates = random_viewpoints(centroid, 5 * k, view_rng)
                    names = []
                fruit_views: dict[int, dict] = {f.id: {} for f in plant.fruits}
                done = 0
                for vi, vp in enumerate(candidates):
                    if viewpoints == "random" and done >= k:
                        break
                    res = world.move_camera_to(vp.T_base_cam)
                    if not res.ok:
                        unreachable.append({"plant": pi, "viewpoint": vp.name, "position_error_m": round(res.position_error_m, 6),
                                            "rotation_error_rad": round(res.rotation_error_rad, 6),
                                            "T_base_cam_requested": _r(vp.T_base_cam)})
                        if viewpoints == "quarter-sphere":
                            bar.advance(task)
                        continue
                    vname = vp.name if viewpoints == "quarter-sphere" else f"rand{done:02d}"
                    name = f"p{pi:03d}_{vname}"
                    frame_rng = np.random.default_rng(np.random.SeedSequence([view_seed, vi]))
                    rr = world.render(camera, depth, rng=frame_rng, camera_effects=camera_effects)
                    writer.add(name, rr.rgb, rr.depth_m, rr.T_base_cam)
                    write_image(root / "masks" / f"{name}.png", rr.instance_ids)
                    if rr.rgb_right is not None:
                        write_image(root / "rgb_right" / f"{name}.png", rr.rgb_right)
                    truth = view_truth(plant.fruits, rr.instance_ids, rr.T_base_cam, camera)
                    image_id = len(coco_images) + 1
                    coco_images.append({"id": image_id, "file_name": f"rgb/{name}.png", "width": width, "height": height})
                    for f in plant.fruits:
                        t = truth[f.id]
                        fruit_views[f.id][name] = {"visible_fraction": t["visible_fraction"], "bbox_xyxy": t["bbox_xyxy"],
                                                   "area_px": t["area_px"], "center_px": t["center_px"],
                                                   "center_visible": t["center_visible"]}
                        if t["area_px"] > 0:
                            x0, y0, x1, y1 = t["bbox_xyxy"]
                            coco_anns.append({"id": len(coco_anns) + 1, "image_id": image_id, "category_id": cat_id[f.cls],
                                              "segmentation": _coco_rle(rr.instance_ids == f.id), "area": float(t["area_px"]),
                                              "bbox": [x0, y0, x1 - x0, y1 - y0], "iscrowd": 0, "fruit_id": f.id,
                                              "visible_fraction": t["visible_fraction"]})
                    gt_views[name] = {"plant": pi, "viewpoint": vp.name, "T_base_cam": _r(rr.T_base_cam, 9),
                                      "T_base_cam_requested": _r(vp.T_base_cam, 9), "target_base_m": _r(vp.target_base_m),
                                      "ik_position_error_m": round(res.position_error_m, 7),
                                      "ik_rotation_error_rad": round(res.rotation_error_rad, 7)}
                    names.append(vname)
                    done += 1
                    bar.advance(task)
                if viewpoints == "random" and done < k:
                    bar.advance(task, k - done)
            finally:
                world.close()
            gt_plants.append({"index": pi, "seed": plant_seed, "scene_seed": scene_seed, "variety": plant.variety,
                              "base_m": _r(plant.base_m), "centroid_base_m": _r(plant.centroid_base_m),
                              "n_fruit": len(plant.fruits), "lighting": {kk: v if isinstance(v, str) else _r(v) for kk, v in world.lighting.items()}})
            for f in plant.fruits:
                gt_fruits.append({"id": f.id, "plant": pi, "class": f.cls, "variety": f.variety, "center_base_m": _r(f.center_base_m),
                                  "radii_m": _r(f.radii_m), "R_base_fruit": _r(f.R_base_fruit), "truss": f.truss,
                                  "peduncle_attach_base_m": _r(f.attach_base_m), "maturity": round(float(f.maturity), 4),
                                  "coloured_share": round(float(f.coloured_share), 4), "usda_stage": f.usda_stage,
                                  "views": fruit_views[f.id]})
    extra = {"depth_mode": depth, "sensor": {"kind": depth, "stereo_baseline_m": STEREO_BASELINE_M if depth == "stereo" else None,
                                             "camera_effects": camera_effects},
             "generator": "p2ag simulate", "arm": grasp_config_to_json(sim_grasp_config())}
    writer.close(extra=extra)
    write_json(root / "ground_truth.json", {
        "format": "p2ag-sim-ground-truth/1", "seed": int(seed), "depth_mode": depth, "viewpoints": viewpoints,
        "camera": camera.to_dict(), "classes": list(LABELS), "plants": gt_plants, "views": gt_views,
        "unreachable": unreachable, "fruits": gt_fruits,
    })
    write_json(root / "annotations.json", {
        "info": {"description": "p2ag simulated greenhouse", "seed": int(seed)}, "images": coco_images,
        "annotations": coco_anns, "categories": categories,
    }, indent=None)
    return DatasetSummary(root, n_plants, len(coco_images), len(gt_fruits), len(unreachable), len(coco_anns))


def load_ground_truth(root: str | Path) -> dict:
    """Read ``ground_truth.json`` of a simulated folder."""
    path = Path(root) / "ground_truth.json"
    return read_json(path, missing="no ground_truth.json (not a folder written by p2ag simulate)")
