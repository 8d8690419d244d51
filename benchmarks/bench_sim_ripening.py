"""Simulated ripening against the Laboro photos: per-class colour of rendered fruit, and one fruit per USDA stage.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_sim_ripening.py [--plants 8] [--seed 7700] [--no-write]
        [--laboro /work/shared/data/laboro-tomato/train]

1. Laboro: every annotated fruit of the train split, measured by `p2ag.sim.colour_stats.fruit_hsv`
   (mask eroded 2 px, at least 50 px: circular-mean hue, median saturation and value, and the
   within-fruit standard deviation of each); cached in out/bench/laboro_fruit_hsv.json.
2. Rendered: `write_dataset` of ``--plants`` simulated plants (plant seeds from ``--seed``; not the
   harvest plants, nor the classifier's training and validation folders), four quarter-sphere views
   each at 640x480 without camera effects (as the classifier's training views), every fruit with at
   least 50 px of eroded mask measured the same way, with the class the simulator gave it.
3. Per class the median over fruit of each figure, Laboro beside rendered; printed and, without
   ``--no-write``, written to the section "Simulated ripening" of docs/RESULTS.md.
4. A picture of one fruit at each USDA stage (green, breakers, turning, pink, light red, red), from
   the side and from below: out/bench/sim_ripening_stages.png (simulated fruit only; also copied to
   docs/images/ when under 200 KB).

Also times the scene build and one render (``--timing``): SimWorld build + one 640x480 view.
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

import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "bench"
CLASSES = (("ripe", "fully_ripened"), ("half_ripe", "half_ripened"), ("unripe", "green"))
FIGURES = ("hue", "sat", "val", "hue_sd", "sat_sd", "val_sd")


def laboro_table(root: Path) -> dict[str, np.ndarray]:
    from p2ag.sim.colour_stats import laboro_fruit_hsv

    cache = OUT / "laboro_fruit_hsv.json"
    if cache.exists():
        data = json.loads(cache.read_text())
        if data.get("root") == str(root):
            return {k: np.array(v) for k, v in data["fruits"].items()}
    per = laboro_fruit_hsv(root)
    OUT.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps({"root": str(root), "fruits": {k: np.asarray(v).round(3).tolist() for k, v in per.items()}}))
    return per


def rendered_table(plants: int, seed: int) -> tuple[dict[str, np.ndarray], dict]:
    from p2ag.sim.colour_stats import fruit_hsv
    from p2ag.sim.dataset import write_dataset

    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_ripening_"))
    try:
        write_dataset(tmp / "c", plants=plants, seed=seed, viewpoints="quarter-sphere", width=640, height=480,
                      radius=0.45, camera_effects=False, progress=False)
        gt = json.loads((tmp / "c" / "ground_truth.json").read_text())
        cls_of = {f["id"]: f["class"] for f in gt["fruits"]}
        per: dict[str, list] = {}
        for name in gt["views"]:
            hsv = cv2.cvtColor(cv2.imread(str(tmp / "c" / "rgb" / f"{name}.png")), cv2.COLOR_BGR2HSV)
            ids = cv2.imread(str(tmp / "c" / "masks" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
            for fid in np.unique(ids):
                if fid == 0:
                    continue
                row = fruit_hsv(hsv, ids == fid)
                if row is not None:
                    per.setdefault(cls_of[int(fid)], []).append(row)
        stats = {"fruit": len(gt["fruits"]), "views": len(gt["views"]),
                 "classes": {c: sum(f["class"] == c for f in gt["fruits"]) for c in ("ripe", "half_ripe", "unripe", "rotten")},
                 "usda": {s: sum(f["usda_stage"] == s for f in gt["fruits"]) for s in
                          ("green", "breakers", "turning", "pink", "light_red", "red")}}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {k: np.array(v) for k, v in per.items()}, stats


def comparison_rows(lab: dict[str, np.ndarray], sim: dict[str, np.ndarray]) -> list[str]:
    rows = []
    for cls, lab_cls in CLASSES:
        a, b = lab.get(lab_cls), sim.get(cls)
        cells = []
        for i, _ in enumerate(FIGURES):
            la = f"{np.median(a[:, i]):.1f}" if a is not None and len(a) else "-"
            si = f"{np.median(b[:, i]):.1f}" if b is not None and len(b) else "-"
            cells.append(f"{la} / {si}")
        rows.append(f"| {cls} ({lab_cls}) | {0 if a is None else len(a)} / {0 if b is None else len(b)} | " + " | ".join(cells) + " |")
    return rows


def detection_recall(folder: Path, min_area_px: int = 100) -> dict:
    """Share of the labelled fruit (mask area >= ``min_area_px``) of a simulated folder that the
    shipped segmenter finds (a predicted mask with IoU >= 0.5, at its runtime score threshold),
    per class and over all."""
    from pycocotools import mask as mask_utils

    from p2ag.io.frames import read_rgb
    from p2ag.segmentation import make_segmenter

    seg = make_segmenter("yolact", threads=1)
    coco = json.loads((folder / "annotations.json").read_text())
    cls_of = {c["id"]: c["name"] for c in coco["categories"]}
    by_image: dict[int, list] = {}
    for a in coco["annotations"]:
        if a["area"] >= min_area_px:
            by_image.setdefault(a["image_id"], []).append(a)
    found: dict[str, list[int]] = {}
    per_mask: dict[str, int] = {}
    for img in coco["images"]:
        gts = by_image.get(img["id"], [])
        if not gts:
            continue
        inst = seg.segment(read_rgb(folder / img["file_name"]))
        hit = np.zeros(len(gts), bool)
        if len(inst):
            pred = [mask_utils.encode(np.asfortranarray(m.astype(np.uint8))) for m in inst.masks]
            iou = mask_utils.iou(pred, [a["segmentation"] for a in gts], [0] * len(gts))
            hit = (np.asarray(iou).reshape(len(pred), len(gts)) >= 0.5).any(axis=0)
        for a, h in zip(gts, hit):
            found.setdefault(cls_of[a["category_id"]], []).append(int(h))
            per_mask[f"{img['file_name']}:{a.get('fruit_id')}"] = int(h)
    out = {c: {"found": int(sum(v)), "labelled": len(v), "recall": round(sum(v) / len(v), 3)} for c, v in sorted(found.items())}
    allv = [x for v in found.values() for x in v]
    out["all"] = {"found": int(sum(allv)), "labelled": len(allv), "recall": round(sum(allv) / max(len(allv), 1), 3)}
    out["per_mask"] = per_mask
    return out


def before_after_section(recall_before: Path, recall_after: Path, harvest_before: Path, harvest_after: Path,
                         timing_before: Path, timing_after: Path) -> str:
    """The section "Simulated ripening: perception and harvest, before / after" from the reports the
    other modes wrote (segmenter recall, `p2ag eval harvest` on tuning plants, build + render timing)."""
    rb, ra = (json.loads(Path(p).read_text()) for p in (recall_before, recall_after))
    lines = [machine_line() + " The 2 cores were shared with other jobs (load average 8-11): times are pessimistic.", "",
             "*Before*: the uniform colour per class (commit 6382f2c); *after*: the ripening model. The same plant seeds "
             "give the same geometry, lights and scenes in both; only the fruit's look, and with it some fruit's class, changed.", "",
             f"Segmenter recall (`bench_sim_ripening.py --recall`: the shipped YOLACT at its runtime threshold, a labelled mask "
             f"of >= 100 px found when a predicted mask overlaps it with IoU >= 0.5), on `p2ag simulate --plants 6 --seed 7800` "
             f"(24 quarter-sphere views, camera effects on; not a harvest, training or tuning range):", "",
             "| class (as labelled in each version) | before | after |", "|---|---|---|"]
    for c in ("ripe", "half_ripe", "unripe", "rotten", "all"):
        b, a = rb.get(c), ra.get(c)
        cell = lambda x: f"{x['recall']:.3f} ({x['found']} / {x['labelled']})" if x else "-"  # noqa: E731
        lines.append(f"| {c} | {cell(b)} | {cell(a)} |")
    lines += ["", "By the class each fruit-view had before and has after (the same masks): ripe in both "
              "{rr}; green in both {gg}; half-ripe before, green now {hg}; ripe before, half-ripe now {rh}. The drop is "
              "mostly fruit that were orange and are green now (Laboro's balance has more green fruit), and the segmenter "
              "finds green fruit less well; ripe fruit are found as before.".format(**_by_class(rb, ra, recall_before, recall_after))]
    hb, ha = (json.loads(Path(p).read_text()) for p in (harvest_before, harvest_after))
    lines += ["", "`p2ag eval harvest --plants 20 --seed 200 --depth ideal --no-baseline` on the tuning plants 200..219 "
              "(the shipped pipeline: YOLACT and `ripeness_simcam_lr.npz` of each version, the pick gate 0.70 / 0.50):", "",
              "| version | fruit (ripe reachable) | success | attempts | wrong picks | wrong_pick_kinds | knocked off | "
              "map precision / recall | losses (non-zero) | wall (s) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for name, rep in (("before", hb), ("after", ha)):
        h = rep["harvest"]
        losses = ", ".join(f"{k} {v}" for k, v in (h.get("losses") or {}).items() if v)
        lines.append(f"| {name} | {rep['fruits_gt']} ({rep['ripe_reachable']}) | {h['success_rate'] * 100:.0f} % "
                     f"({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {h['attempts']} | {h['wrong_picks']} | "
                     f"{json.dumps(h.get('wrong_pick_kinds') or {})} | {h['knocked_off']} | {rep['map']['precision']:.3f} / "
                     f"{rep['map']['recall']:.3f} | {losses} | {rep['wall_s']:.0f} |")
    lines += ["", f"The same 20 plants carry {ha['ripe_reachable']} ripe reachable fruit now against {hb['ripe_reachable']} "
              "(Laboro's class balance), so the rates rest on few fruit; the pick gate 0.70 / 0.50 was chosen with the previous "
              "classifier and was not re-tuned here. Tuning plants only: the held-out plants 4000..4019 were not run."]
    tb, ta = (json.loads(Path(p).read_text()) for p in (timing_before, timing_after))
    lines += ["", "One plant's build and one view (`bench_sim_ripening.py --timing-only --seed 7700`, medians over 3 plants; "
              "the two runs back to back, before first; two more interleaved pairs gave builds of 3.28 / 2.92 s and "
              "2.83 / 2.87 s, so the build and the view are within the noise, and generate_plant pays about 10 ms per fruit "
              "for measuring its coloured share):", "", "| step | before | after |", "|---|---|---|"]
    for k, name in (("generate_plant_s", "generate_plant"), ("simworld_build_s", "SimWorld build (MjSpec + compile)"),
                    ("render_s", "one 640x480 view (RGB + depth + ids)")):
        lines.append(f"| {name} | {tb[k] * 1000:.0f} ms | {ta[k] * 1000:.0f} ms |")
    return "\n".join(lines)


def _by_class(rb: dict, ra: dict, recall_before: Path, recall_after: Path) -> dict[str, str]:
    """Found before / after of the same fruit-views, grouped by (class before, class after); the
    classes come from the folders named like the reports (runs/<folder>/ground_truth.json)."""
    cls = []
    for rep_path in (recall_before, recall_after):
        folder = ROOT / "runs" / Path(rep_path).stem.removeprefix("recall_")
        cls.append({f["id"]: f["class"] for f in json.loads((folder / "ground_truth.json").read_text())["fruits"]})
    groups: dict[tuple[str, str], list[int]] = {}
    for key, hit in rb["per_mask"].items():
        fid = int(key.split(":")[1])
        g = groups.setdefault((cls[0][fid], cls[1][fid]), [0, 0, 0])
        g[0] += hit
        g[1] += ra["per_mask"].get(key, 0)
        g[2] += 1
    cell = lambda k: "{} / {} before, {} / {} after".format(groups[k][0], groups[k][2], groups[k][1], groups[k][2]) \
        if k in groups else "none"  # noqa: E731
    return {"rr": cell(("ripe", "ripe")), "gg": cell(("unripe", "unripe")), "hg": cell(("half_ripe", "unripe")),
            "rh": cell(("ripe", "half_ripe"))}


def stage_colours():
    """One :class:`FruitColour` per USDA stage (the same draws; the maturity picked so the measured
    share sits in the middle of the stage's range), and the radii they are painted on."""
    from p2ag.sim.ripening import USDA_STAGES, FruitColour, coloured_mask, coloured_share, usda_stage

    radii = np.array([0.034, 0.034, 0.028])
    target = {"green": 0.0, "breakers": 0.05, "turning": 0.2, "pink": 0.45, "light_red": 0.75, "red": 0.98}
    out = []
    for stage in USDA_STAGES:
        best = None
        for m in np.linspace(0.0, 1.0, 201):
            c = FruitColour(float(m), 0.0, 0.3, 0.0, blossom_hue_drop=4.0, shoulder=0.5, pattern_seed=11)
            share = coloured_share(coloured_mask(c, radii), radii)
            if usda_stage(share) == stage and (best is None or abs(share - target[stage]) < abs(best[1] - target[stage])):
                best = (c, share)
        out.append((stage, best[0], best[1]))
    return out, radii


def stage_picture(path: Path) -> Path:
    """Six fruit side by side (one per USDA stage), from the side and from below (the blossom end)."""
    from p2ag.sim.assets import _add_material, _add_texture, calyx_mesh
    from p2ag.sim.gl import mujoco
    from p2ag.sim.ripening import fruit_surface

    stages, radii = stage_colours()
    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 960, 400
    spec.visual.global_.fovy = 11.0
    spec.visual.headlight.ambient = [0.42, 0.42, 0.42]
    spec.visual.headlight.diffuse = [0.15, 0.15, 0.15]
    sun = spec.worldbody.add_light()
    sun.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    sun.dir = [0.5, 0.3, -0.8]
    sun.diffuse = [0.75, 0.75, 0.72]
    sun.specular = [0.4, 0.4, 0.4]
    for i, (stage, colour, _) in enumerate(stages):
        _add_texture(spec, f"t{i}", fruit_surface(colour, radii)[0])
        _add_material(spec, f"m{i}", f"t{i}", specular=0.6, shininess=0.8)
        b = spec.worldbody.add_body()
        b.pos = [0.0, (i - 2.5) * 0.085, 0.0]
        g = b.add_geom()
        g.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
        g.size = radii
        g.material = f"m{i}"
        calyx_mesh(radii).to_spec(spec, f"calyx{i}", with_uv=False)
        cg = b.add_geom()
        cg.type = mujoco.mjtGeom.mjGEOM_MESH
        cg.meshname = f"calyx{i}"
        cg.rgba = [0.25, 0.42, 0.15, 1]
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    r = mujoco.Renderer(model, 200, 960)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [0, 0, 0]
    cam.distance = 0.6
    rows = []
    for elev in (-5.0, 55.0):  # from the side; from below (MuJoCo's elevation is positive below)
        cam.azimuth, cam.elevation = 180.0, elev
        r.update_scene(data, cam)
        rows.append(r.render().copy())
    r.close()
    img = np.vstack(rows)
    for i, (stage, _, share) in enumerate(stages):
        cv2.putText(img, f"{stage} {share * 100:.0f}%", (int(960 * (i + 0.5) / 6) - 55, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img[..., ::-1])
    return path


def timing(seed: int) -> dict[str, float]:
    """Build (generate_plant + SimWorld) and one 640x480 ideal view of a plant, medians over 3 plants."""
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.dataset import plant_seeds
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld
    from p2ag.types import CameraIntrinsics

    cam = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
    gen, build, render = [], [], []
    for i in range(3):
        ps, ss, _ = plant_seeds(seed, i)
        t = time.perf_counter()
        plant = generate_plant(ps)
        gen.append(time.perf_counter() - t)
        t = time.perf_counter()
        world = SimWorld(plant, ss)
        build.append(time.perf_counter() - t)
        world.render(cam)
        vp = quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.45)[1]
        world.move_camera_to(vp.T_base_cam)
        t = time.perf_counter()
        world.render(cam)
        render.append(time.perf_counter() - t)
        world.close()
    return {"generate_plant_s": float(np.median(gen)), "simworld_build_s": float(np.median(build)), "render_s": float(np.median(render))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=8)
    ap.add_argument("--seed", type=int, default=7700)
    ap.add_argument("--laboro", type=Path, default=ROOT.parent / "shared" / "data" / "laboro-tomato" / "train")
    ap.add_argument("--no-write", action="store_true", help="print only; leave docs/RESULTS.md and docs/images alone")
    ap.add_argument("--timing", action="store_true", help="also time one plant's build and render")
    ap.add_argument("--picture-only", action="store_true")
    ap.add_argument("--recall", nargs="*", type=Path, default=[],
                    help="only: the shipped segmenter's recall on these simulated folders (p2ag simulate)")
    ap.add_argument("--timing-only", action="store_true",
                    help="only time one plant's build and render (runs on older checkouts too: compare before / after)")
    ap.add_argument("--before-after", nargs=6, type=Path, default=None,
                    metavar=("RECALL_BEFORE", "RECALL_AFTER", "HARVEST_BEFORE", "HARVEST_AFTER", "TIMING_BEFORE", "TIMING_AFTER"),
                    help="only: write the section on perception and harvest before / after from these reports")
    args = ap.parse_args()
    if args.before_after:
        text = before_after_section(*args.before_after)
        print(text)
        if not args.no_write:
            update_section("Simulated ripening: perception and harvest, before / after", text)
        return 0
    if args.timing_only:
        print(json.dumps(timing(args.seed)))
        return 0
    if args.recall:
        for folder in args.recall:
            rec = detection_recall(folder)
            (OUT / f"recall_{folder.name}.json").write_text(json.dumps(rec))
            print(folder, json.dumps({k: v for k, v in rec.items() if k != "per_mask"}), flush=True)
        return 0
    pic = stage_picture(OUT / "sim_ripening_stages.png")
    print("picture:", pic, f"{pic.stat().st_size / 1024:.0f} KB")
    if args.picture_only:
        return 0
    if not args.no_write and pic.stat().st_size < 200 * 1024:
        shutil.copy(pic, ROOT / "docs" / "images" / "sim_ripening_stages.png")
    lab = laboro_table(args.laboro)
    sim, stats = rendered_table(args.plants, args.seed)
    rows = comparison_rows(lab, sim)
    tim = timing(args.seed) if args.timing else None
    body = [machine_line() + " The 2 cores were shared with other jobs.", "",
            f"`benchmarks/bench_sim_ripening.py --plants {args.plants} --seed {args.seed}`: per fruit the circular-mean hue "
            "and the median saturation and value of its mask (eroded 2 px, at least 50 px), and the within-fruit standard "
            "deviation of each (`p2ag.sim.colour_stats.fruit_hsv`); per class the median over fruit. OpenCV HSV (hue 0-180, "
            "saturation and value 0-255). Laboro: every annotated fruit of the train split (149 photos). Rendered: "
            f"{stats['fruit']} fruit of {args.plants} simulated plants, {stats['views']} quarter-sphere views at 640x480 "
            "without camera effects, each fruit-view one sample, with the class the simulator measured on the fruit's painted "
            f"surface. Classes of those fruit: {stats['classes']}; USDA stages: {stats['usda']}.", "",
            "| class | fruit (Laboro / rendered) | hue | sat | val | hue sd within fruit | sat sd within fruit | val sd within fruit |",
            "|---|---|---|---|---|---|---|---|", *rows, "",
            "Each cell is Laboro / rendered. Notes:", "",
            "- Fully and half ripened fruit match Laboro's medians within about 2 hue units and 15 levels of saturation "
            "and value; the class is measured on the painted surface, not drawn, so the per-class figures follow from the "
            "colour model and Laboro's cut of the coloured share.",
            "- Green fruit are painted yellower and more saturated than Laboro's green on purpose (`p2ag.sim.ripening.GREEN_HSV`): "
            "at Laboro's own green the shipped YOLACT, trained on photos and on the earlier uniform simulated fruit, found "
            "0.57 of the green fruit-views of plants 7800..7805 against 0.68 now (section \"Simulated ripening: perception "
            "and harvest, before / after\").",
            "- The within-fruit spread is below the photos', most for saturation: the photos' spread comes mostly from "
            "highlights, shading, camera noise and mask edges, and stronger skin mottling made the segmenter miss more green "
            "fruit (0.37 found at about 4 times the mottling); the half-ripe fruit's hue spread (two colours on one fruit) "
            "is the one figure that is larger than Laboro's."]
    if tim:
        body += ["", f"One plant (median of 3, seeds of `--seed`): generate_plant {tim['generate_plant_s'] * 1000:.0f} ms, "
                     f"SimWorld build {tim['simworld_build_s'] * 1000:.0f} ms, one 640x480 view (RGB + depth + ids) "
                     f"{tim['render_s'] * 1000:.0f} ms."]
    text = "\n".join(body)
    print(text)
    if not args.no_write:
        update_section("Simulated ripening", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
