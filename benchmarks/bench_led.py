"""Ripeness under narrow-band LED grow light: the default models, the simulated light, and calibration on eight photos.

Data, and what each is for:

- training (the shipped defaults): Laboro ``train`` split (``laboro_split``) + extra-640 + OK/NG
  ``train`` split (``okng_split``), each photo also seen under ``--copies`` random narrow-band LED
  lights (:func:`p2ag.colour.narrow_band_led`) when a recipe asks for them;
- tuning: the Laboro val split (untouched, and under the fixed :data:`p2ag.colour.NARROW_BAND_LED`
  and ``led_purple`` lights) and the OK/NG val split: the recipe is chosen on these;
- the grower's data: ``tomato-plant-factory-calib`` (8 photos under purple LED light, 167 boxes
  green -> unripe, red -> ripe). The default models never see it in training or in the choice of
  recipe; their figures on it are a look, not a held-out score. The calibrated model is scored by
  leave-one-photo-out cross-validation over the 8 photos (every photo is scored by a model that did
  not see it, its strength chosen by an inner cross-validation over the other seven).

Reported: exact (red = ripe, green = unripe), red/green (ripe or half-ripe = red), the share of
green fruit called ripe or half-ripe, and confusion matrices; a colour table of the simulated light
against the eight photos, and a picture (out/bench/led_simulated_vs_real.jpg: it shows a Laboro photo and
calibration photos, which stay out of the repository).

    python benchmarks/bench_led.py [--copies 2] [--ship] [--no-results]
    python benchmarks/bench_led.py --speed runs/led/ripeness_lr_before.npz src/p2ag/models/ripeness_lr.npz

The rerun of 2026-12-22 (issue 23; nothing shipped: the shipped LR on today's features, after core_mask's exact
distances, against the same recipe fitted again; every wrong crop listed; the hand-written look at them is
benchmarks/led_looked_at_2026-12-22.md):

    python benchmarks/bench_led.py --recipes colour_foliage_core_texture:shades_of_grey_leaf:0:0.001 \
        --default colour_foliage_core_texture:shades_of_grey_leaf:0:0.001 --before src/p2ag/models/ripeness_lr.npz --no-results
    python benchmarks/bench_led.py --calibration-variants src/p2ag/models/ripeness_lr.npz
    python benchmarks/bench_led.py --from-json runs/led/bench_led.json --looked-at benchmarks/led_looked_at_2026-12-22.md \
        --section "Ripeness under LED grow light: rerun on exact core distances (issue 23)"

The LR shipped on 2026-12-21 22:00 UTC (features colour_foliage_core_texture; the one before is at c758786):

    git show c758786:src/p2ag/models/ripeness_lr.npz > runs/led/ripeness_lr_before.npz
    python benchmarks/bench_led.py --recipes colour_foliage_texture:shades_of_grey_leaf:0:0.001,colour_foliage_core_texture:shades_of_grey_leaf:0:0.001 \\
        --default colour_foliage_core_texture:shades_of_grey_leaf:0:0.001 --before runs/led/ripeness_lr_before.npz --ship --ship-kinds lr

The LR shipped on 2026-12-21 18:00 UTC (white balance shades_of_grey_leaf; the one before is at 398440c):

    git show 398440c:src/p2ag/models/ripeness_lr.npz > runs/led/ripeness_lr_before.npz
    python benchmarks/bench_led.py --recipes colour_foliage_texture:shades_of_grey:0:0.001,colour_foliage_texture:shades_of_grey_leaf:0:0.001 \\
        --default colour_foliage_texture:shades_of_grey_leaf:0:0.001 --before runs/led/ripeness_lr_before.npz --ship --ship-kinds lr
    python benchmarks/bench_led.py --gate-sweep src/p2ag/models/ripeness_lr.npz      # the foliage gate's bounds (tuning)
    python benchmarks/bench_led.py --from-json runs/led/bench_led.json              # rewrite the RESULTS section

The recipe of the LR shipped on 2026-12-16 (the earlier one is at 6382f2c):

    git show 6382f2c:src/p2ag/models/ripeness_lr.npz > runs/led/ripeness_lr_before.npz
    python benchmarks/bench_led.py --also-calibrate colour_texture:leaf:0
    python benchmarks/bench_led.py --recipes colour_texture:shades_of_grey:0,colour_texture:shades_of_grey:0:0.001,\\
        colour_foliage_texture:shades_of_grey:0,colour_foliage_texture:shades_of_grey:0:0,\\
        colour_foliage_texture:shades_of_grey:0:0.001,colour_foliage_texture:shades_of_grey:0:0.005 \\
        --default colour_foliage_texture:shades_of_grey:0:0.001 --before runs/led/ripeness_lr_before.npz --ship --ship-kinds lr

Features are cached in runs/led/ (``--refresh`` recomputes them).
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from p2ag import LABELS  # noqa: E402
from p2ag.classification.data import CropSet, Source, load_crops  # noqa: E402
from p2ag.classification.features import COLOUR_DIM, CHROMA_DIM, FOLIAGE_SETS, TEXTURE_DIM, feature_dim  # noqa: E402
from p2ag.colour import ILLUMINANTS, NARROW_BAND_LED, apply_illuminant  # noqa: E402
from bench_robustness import copy_index, red_green  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
CACHE = ROOT / "runs" / "led"
ALL = "colour_chroma_texture"  # extracted once; the other two sets are column slices of it
FOLIAGE_CORE = "colour_foliage_core_texture"  # extracted once; colour_foliage_texture is its first 161 columns
CACHE_VERSION = "1"
RIPE, HALF, UNRIPE, ROTTEN = (LABELS.index(n) for n in ("ripe", "half_ripe", "unripe", "rotten"))
CALIB = "tomato-plant-factory-calib"
BEFORE_SETS = ("colour_texture", "colour_foliage_texture", "colour_foliage_core_texture")  # what --before may be
SECTION = "Ripeness under LED grow light"  # the section --section replaces by default


def source_set(feature_set: str) -> str:
    """The feature set extracted (and cached) for ``feature_set``: ``colour_chroma_texture``, of which the
    colour / chroma / texture sets are column slices, or ``colour_foliage_core_texture``, of which
    ``colour_foliage_texture`` is the first columns (the two foliage sets share one cache)."""
    return FOLIAGE_CORE if feature_set in FOLIAGE_SETS else ALL


def matrix(cs: CropSet, feature_set: str) -> np.ndarray:
    """The ``feature_set`` features of a crop set from :func:`crops` (extracted as :func:`source_set` says)."""
    if feature_set in FOLIAGE_SETS:
        return cs.features[FOLIAGE_CORE][:, : feature_dim(feature_set)]
    return cs.features[ALL][:, columns(feature_set)]


def columns(feature_set: str) -> np.ndarray:
    """Columns of a ``colour_chroma_texture`` vector that make up ``feature_set``."""
    colour = np.arange(COLOUR_DIM)
    chroma = COLOUR_DIM + np.arange(CHROMA_DIM)
    texture = COLOUR_DIM + CHROMA_DIM + np.arange(TEXTURE_DIM)
    return {"colour_texture": np.concatenate([colour, texture]), "chroma_texture": np.concatenate([chroma, texture]),
            "colour_chroma_texture": np.arange(COLOUR_DIM + CHROMA_DIM + TEXTURE_DIM)}[feature_set]


def _src(rel: str, whole: bool = False) -> Source:
    return Source(DATA / rel / "annotations.json", DATA / rel / "images", whole)


TRAIN = {"laboro_train": (_src("laboro-tomato/train"), "train", False),
         "laboro_extra640": (_src("laboro-tomato/extra-640", True), "train", False),
         "okng_train": (_src("tomato-ok-ng/train"), "train", True)}
VAL = {"laboro_val": (_src("laboro-tomato/train"), "val", False), "okng_val": (_src("tomato-ok-ng/train"), "val", True)}
GROWER = (_src(CALIB), "all", False)


def _cache_path(name: str, spec: tuple[Source, str, bool], white_balance: str, light: str, copies: int,
                extracted: str = ALL) -> Path:
    src, split, ok_ng = spec
    from p2ag.colour import PURPLE_FOLIAGE

    key = json.dumps([CACHE_VERSION, name, str(src), split, ok_ng, white_balance, light, copies]
                     + ([] if extracted == ALL else [extracted]) + (list(PURPLE_FOLIAGE) if white_balance == "shades_of_grey_leaf" else []))
    tag = "" if extracted == ALL else f"{extracted}__"
    return CACHE / f"{name}__{tag}{light}__{white_balance}__c{copies}__{hashlib.sha1(key.encode()).hexdigest()[:8]}.npz"


def crops(name: str, spec: tuple[Source, str, bool], white_balance: str, light: str = "none", copies: int = 0,
          refresh: bool = False, extracted: str = ALL) -> CropSet:
    """Features (``extracted``: ``colour_chroma_texture`` or a foliage set) of one crop set, cached;
    ``sources[0]['copy']`` gives each crop's copy (0 = the photo as it is, 1.. = under a random
    narrow-band LED light)."""
    src, split, ok_ng = spec
    path = _cache_path(name, spec, white_balance, light, copies, extracted)
    if path.is_file() and not refresh:
        z = np.load(path, allow_pickle=False)
        return CropSet({extracted: z["X"]}, z["y"], list(z["groups"]), None, 0, [{"copy": z["copy"]}],
                       {extracted: float(z["seconds"])}, z["damage"])
    il = {"narrow_band_led": NARROW_BAND_LED, **ILLUMINANTS}[light]
    cast = None if light == "none" else (lambda rgb: apply_illuminant(rgb, il))
    t = time.time()
    cs = load_crops(src, [extracted], split=split, ok_ng=ok_ng, transform=cast, white_balance=white_balance,
                    illuminant_copies=copies, narrow_band_share=1.0)
    copy = copy_index(cs.groups, copies)
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, X=cs.features[extracted], y=cs.y, groups=np.array(cs.groups), copy=copy,
             seconds=np.array(cs.feature_seconds[extracted]),
             damage=cs.damage_only)
    tmp.replace(path)
    print(f"  {name} {extracted} light={light} wb={white_balance} copies={copies}: {len(cs)} crops ({time.time() - t:.0f} s)", flush=True)
    return CropSet(cs.features, cs.y, cs.groups, None, 0, [{"copy": copy}], cs.feature_seconds, cs.damage_only)


def training(white_balance: str, copies: int, cached_copies: int, feature_set: str) -> tuple[np.ndarray, ...]:
    Xs, ys, ds = [], [], []
    for name, spec in TRAIN.items():
        # without LED copies, a cache made without them will do (it is the copy-0 part of one made with them)
        src_set = source_set(feature_set)
        cc = 0 if copies == 0 and not _cache_path(name, spec, white_balance, "none", cached_copies, src_set).is_file() else cached_copies
        cs = crops(name, spec, white_balance, "none", cc, extracted=src_set)
        keep = cs.sources[0]["copy"] <= copies
        Xs.append(matrix(cs, feature_set)[keep])
        ys.append(cs.y[keep])
        ds.append(cs.damage_only[keep])
    return np.concatenate(Xs), np.concatenate(ys), np.concatenate(ds)


# ----------------------------------------------------------------------------- the simulated light against the photos

LIGHTS = ("none", "narrow_band_led", "led_purple")
PICTURE = ROOT / "out" / "bench" / "led_simulated_vs_real.jpg"  # made of dataset photos: kept out of the repository


def _foliage(spec: tuple[Source, str, bool], white_balance: str, light: str) -> np.ndarray:
    """Per photo: log(R/G), log(B/G) of the ``leaf`` estimate (median of the mid-bright non-fruit
    pixels) of the white-balanced photo, i.e. the foliage's colour relative to the scene light."""
    from p2ag.classification.features import balanced_image, fruit_region
    from p2ag.colour import GRID_STRIDE, estimate_light
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.io.splits import laboro_split

    src, split, _ = spec
    ds = CocoDataset.load(src.annotations)
    il = {"narrow_band_led": NARROW_BAND_LED, **ILLUMINANTS}[light]
    out = []
    for im in ds.images:
        if split != "all" and laboro_split(im.file_name) != split:
            continue
        rgb = apply_illuminant(read_rgb(ds.image_path(im, src.images)), il)
        anns = ds.annotations(im.id)
        masks = [ds.mask(a) for a in anns]
        boxes = np.array([a.bbox_xyxy for a in anns], np.float64).reshape(-1, 4)
        bal = balanced_image(rgb, white_balance, masks, boxes)
        est = estimate_light(bal, "leaf", fruit_region(rgb.shape[:2], masks, boxes, GRID_STRIDE))
        if est is not None:
            out.append([np.log(est[0] / est[1]), np.log(est[2] / est[1])])
    return np.array(out)


def colour_table(white_balance: str) -> list[dict]:
    """Median (over crops) of each crop's median log(R/G) and log(B/G) in linear RGB after the white
    balance, per class, and the foliage's (median over photos), on the Laboro val split under each
    light and on the eight LED photos."""
    from p2ag.classification.features import QUANTILES

    med = len(QUANTILES) // 2
    i_rg, i_bg = COLOUR_DIM + 4 + med, COLOUR_DIM + 4 + len(QUANTILES) + med  # in colour_chroma_texture
    rows = []
    sets = [(f"Laboro val, {light}", crops("laboro_val", VAL["laboro_val"], white_balance, light), VAL["laboro_val"], light)
            for light in LIGHTS] + [("the 8 LED photos", crops("grower", GROWER, white_balance), GROWER, "none")]
    for name, cs, spec, light in sets:
        row = {"set": name}
        for lab in ("ripe", "half_ripe", "unripe"):
            sel = cs.y == LABELS.index(lab)
            row[lab] = None if not sel.any() else [round(float(np.median(cs.features[ALL][sel, i_rg])), 2),
                                                   round(float(np.median(cs.features[ALL][sel, i_bg])), 2)]
        fol = _foliage(spec, white_balance, light)
        row["foliage"] = [round(float(v), 2) for v in np.median(fol, axis=0)]
        rows.append(row)
    return rows


def picture() -> None:
    """out/bench/led_simulated_vs_real.jpg: a Laboro val photo as it is, under the simulated
    narrow-band LED light and under the led_purple cast, and two of the eight LED photos."""
    import cv2

    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.io.splits import laboro_split

    src = VAL["laboro_val"][0]
    ds = CocoDataset.load(src.annotations)
    im = next(i for i in ds.images if laboro_split(i.file_name) == "val" and len(ds.annotations(i.id)) >= 8)
    rgb = read_rgb(ds.image_path(im, src.images))
    tiles = [rgb, apply_illuminant(rgb, NARROW_BAND_LED), apply_illuminant(rgb, ILLUMINANTS["led_purple"])]
    g = GROWER[0]
    tiles += [read_rgb(g.images / n) for n in ("0273.jpg", "0342.jpg", "0161.jpg")]
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_AREA) for t in tiles]
    labels = ["Laboro val photo", "simulated narrow-band LED", "led_purple cast (gains only)", "LED photo 0273", "LED photo 0342",
              "LED photo 0161"]
    for t, text in zip(tiles, labels):
        cv2.putText(t, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    grid = np.concatenate([np.concatenate(tiles[:3], 1), np.concatenate(tiles[3:], 1)], 0)
    PICTURE.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(grid, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    PICTURE.write_bytes(buf.tobytes())
    print(f"wrote {PICTURE} ({PICTURE.stat().st_size} bytes; image {im.file_name})")


# ----------------------------------------------------------------------------- scores


def grower_scores(y: np.ndarray, pred: np.ndarray) -> dict:
    """Exact (red = ripe, green = unripe), red/green (ripe or half-ripe = red), green called
    ripe or half-ripe, and the 2 x 4 confusion (rows: green, red; columns: LABELS)."""
    green, red = y == UNRIPE, y == RIPE
    called_red = np.isin(pred, [RIPE, HALF])
    conf = [[int(((y == t) & (pred == p)).sum()) for p in range(len(LABELS))] for t in (UNRIPE, RIPE)]
    return {"n": int(y.size), "exact": round(float((pred == y).mean()), 4),
            "red_green": round(float(np.where(red, called_red, pred == UNRIPE).mean()), 4),
            "green_called_red": int((green & called_red).sum()), "green": int(green.sum()),
            "green_called_ripe": int((green & (pred == RIPE)).sum()),
            "green_called_red_share": round(float(called_red[green].mean()), 4), "confusion": conf}


def val_scores(clf, white_balance: str, feature_set: str) -> dict:  # noqa: ANN001
    from p2ag.classification.evaluate import metrics

    out = {}
    ex = source_set(feature_set)
    for light in ("none", "narrow_band_led", "led_purple"):
        cs = crops("laboro_val", VAL["laboro_val"], white_balance, light, extracted=ex)
        pred = clf.predict_proba_features(matrix(cs, feature_set)).argmax(1)
        out[f"laboro_val_{light}"] = {"accuracy": metrics(cs.y, pred)["accuracy"], "red_green": red_green(cs.y, pred),
                                      "green_called_red_share": round(float(np.isin(pred[cs.y == UNRIPE], [RIPE, HALF]).mean()), 4)}
    cs = crops("okng_val", VAL["okng_val"], white_balance, extracted=ex)
    pred = clf.predict_proba_features(matrix(cs, feature_set)).argmax(1)
    m = metrics(cs.y, pred)
    out["okng_val"] = {"accuracy": m["accuracy"], "rotten_vs_sound": m["rotten_vs_sound"]["accuracy"]}
    g = crops("grower", GROWER, white_balance, extracted=ex)
    out["grower_look"] = grower_scores(g.y, clf.predict_proba_features(matrix(g, feature_set)).argmax(1))
    return out


def parse_recipe(text: str) -> tuple[str, str, int, float | None]:
    """``FEATURES:WB:COPIES[:CLIP]`` -> (feature set, white balance, LED copies, clip quantile or None)."""
    parts = text.split(":")
    if len(parts) not in (3, 4):
        raise SystemExit(f"a recipe is FEATURES:WB:COPIES[:CLIP], got {text!r}")
    return parts[0], parts[1], int(parts[2]), float(parts[3]) if len(parts) == 4 else None


_FITS: dict[tuple, tuple] = {}


def fit(kind: str, white_balance: str, copies: int, cached_copies: int, feature_set: str, clip: float | None = None):  # noqa: ANN201
    """The model of one recipe, trained on the training crops (a fit is deterministic: each recipe is fitted once per run)."""
    from p2ag.classification.train import fit_classifier

    key = (kind, white_balance, copies, cached_copies, feature_set, clip)
    if key not in _FITS:
        X, y, damage = training(white_balance, copies, cached_copies, feature_set)
        meta = {"training": "real", "sources": list(TRAIN), "narrow_band_copies": copies,
                "licences": ["Laboro Tomato: CC BY-NC-SA 4.0 (non-commercial)", "tomato-ok-ng: none stated upstream"]}
        _FITS[key] = (fit_classifier(kind, X, y, feature_set, damage_only=damage, seed=0, meta=meta, white_balance=white_balance,
                                     clip_quantile=clip), len(y))
    return _FITS[key]


def compare(recipes: list[tuple[str, str, int, float | None]], cached_copies: int, kinds: list[str]) -> list[dict]:
    runs = []
    for kind in kinds:
        for fs, wb, c, q in recipes:
            t = time.time()
            clf, n = fit(kind, wb, c, cached_copies, fs, q)
            res = val_scores(clf, wb, fs)
            run = {"model": kind, "features": fs, "white_balance": wb, "copies": c, "clip": q, "train_crops": n,
                   "bytes": len(clf.to_bytes()), "fit_s": round(time.time() - t, 1), "val": res}
            runs.append(run)
            g = res["grower_look"]
            print(f"{kind} {fs:22s} wb={wb:14s} c={c} clip={q}: laboro {res['laboro_val_none']['accuracy']:.3f} "
                  f"nbLED {res['laboro_val_narrow_band_led']['accuracy']:.3f}/{res['laboro_val_narrow_band_led']['red_green']:.3f} "
                  f"purple {res['laboro_val_led_purple']['accuracy']:.3f} okng {res['okng_val']['accuracy']:.3f} | grower exact "
                  f"{g['exact']:.3f} rg {g['red_green']:.3f} green->red {g['green_called_red']}/{g['green']} "
                  f"({run['bytes']} B, {run['fit_s']} s)", flush=True)
    return runs


def calibrated(base, white_balance: str, feature_set: str, within_one_crop: bool = True) -> dict:  # noqa: ANN001
    """Nested leave-one-photo-out over the eight photos: each photo is scored by ``base`` calibrated
    on the other seven, at the strength that an inner leave-one-photo-out over those seven chose (as
    ``p2ag train classifier --calibrate`` chooses it)."""
    from p2ag.classification.train import calibrate, choose_strength

    g = crops("grower", GROWER, white_balance, extracted=source_set(feature_set))
    X, y, photos = matrix(g, feature_set), g.y, np.array(g.groups)
    pred = np.zeros(y.size, np.int64)
    chosen = {}
    t = time.process_time()
    for p in np.unique(photos):
        train = photos != p
        st, _ = choose_strength(base, X[train], y[train], photos[train], within_one_crop=within_one_crop)
        cal = calibrate(base, X[train], y[train], strength=st)
        pred[~train] = cal.predict_proba_features(X[~train]).argmax(1)
        chosen[str(p)] = st
    cpu = time.process_time() - t
    t = time.process_time()
    st_all, scores = choose_strength(base, X, y, photos, within_one_crop=within_one_crop)
    calibrate(base, X, y, strength=st_all)
    bad = (y == UNRIPE) & np.isin(pred, [RIPE, HALF])
    return {**grower_scores(y, pred), "pred": pred.tolist(), "per_photo": {str(p): int((bad & (photos == p)).sum()) for p in np.unique(photos)},
            "red_called_green_per_photo": {str(p): int(((y == RIPE) & (pred == UNRIPE) & (photos == p)).sum()) for p in np.unique(photos)},
            "strengths": chosen, "strength_all_photos": st_all, "strength_scores": scores,
            "nested_cv_cpu_s": round(cpu, 1), "one_calibration_cpu_s": round(time.process_time() - t, 1)}


def feature_names(feature_set: str) -> list[str]:
    """A readable name for every column of ``feature_set`` (colour_texture, colour_chroma_texture, colour_foliage_texture or
    colour_foliage_core_texture)."""
    from p2ag.classification.features import AB_BINS, BG_BINS, HUE_BINS, QUANTILES, RG_BINS, SAT_BINS, VAL_BINS

    colour = ([f"hue bin {i} ({20 * i}-{20 * i + 20} deg)" for i in range(HUE_BINS)] + [f"saturation bin {i}" for i in range(SAT_BINS)]
              + [f"value bin {i}" for i in range(VAL_BINS)] + ["L mean", "a mean", "b mean", "L std", "a std", "b std", "hue cos", "hue sin"]
              + [f"{c} q{int(q * 100)}" for c in ("hue", "L", "a", "b") for q in QUANTILES]
              + [f"a-b cell ({i}, {j}) of {AB_BINS}x{AB_BINS}" for i in range(AB_BINS) for j in range(AB_BINS)])
    foliage = (["log(R/G) - foliage's, mean", "log(B/G) - foliage's, mean"]
               + [f"{c} - foliage's, q{int(q * 100)}" for c in ("log(R/G)", "log(B/G)") for q in QUANTILES]
               + [f"relative log ratios, cell ({i}, {j}) of {RG_BINS}x{BG_BINS}" for i in range(RG_BINS) for j in range(BG_BINS)])
    texture = [f"texture {i}" for i in range(TEXTURE_DIM)]
    if feature_set == "colour_foliage_texture":
        return colour + foliage + texture
    if feature_set == "colour_foliage_core_texture":
        return colour + foliage + texture + [f"core: {n}" for n in colour + foliage]
    if feature_set == "colour_chroma_texture":
        return colour + [f"chroma {i}" for i in range(CHROMA_DIM)] + texture
    every = colour + [f"chroma {i}" for i in range(CHROMA_DIM)] + texture
    return [every[i] for i in columns(feature_set)]


def diagnosis(clf, white_balance: str, feature_set: str) -> dict:  # noqa: ANN001
    """Why green fruit of the eight photos come out red under ``clf``: the features that push the green
    crops it calls ripe or half-ripe towards those classes most (weight difference times the
    standardised feature's distance from the Laboro val green crops' mean), with their z-scores, and
    those crops per photo."""
    names = feature_names(feature_set)
    ex = source_set(feature_set)
    g = crops("grower", GROWER, white_balance, extracted=ex)
    v = crops("laboro_val", VAL["laboro_val"], white_balance, extracted=ex)
    X = matrix(g, feature_set)
    pred = clf.predict_proba_features(X).argmax(1)
    bad = (g.y == UNRIPE) & np.isin(pred, [RIPE, HALF])
    z = clf.standardise(X)
    zv = clf.standardise(matrix(v, feature_set))[v.y == UNRIPE].mean(0)
    k = clf.classes.tolist()
    W = clf.params["coef"]
    push = (z[bad].mean(0) - zv) * (np.maximum(W[k.index(RIPE)], W[k.index(HALF)]) - W[k.index(UNRIPE)])
    top = np.argsort(-push)[:6]
    photos = np.array(g.groups)
    return {"name": clf.name, "green_called_red": int(bad.sum()), "green": int((g.y == UNRIPE).sum()), "push_total": round(float(push.sum()), 1),
            "per_photo": {str(p): int((bad & (photos == p)).sum()) for p in np.unique(photos)},
            "green_per_photo": {str(p): int(((g.y == UNRIPE) & (photos == p)).sum()) for p in np.unique(photos)},
            "top": [{"feature": names[int(i)], "push": round(float(push[i]), 1), "z_grower_bad": round(float(z[bad].mean(0)[i]), 1),
                     "z_laboro_green": round(float(zv[i]), 2)} for i in top]}


def red_green_wrong(y: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """bool per crop: wrong on the red/green axis, a green (unripe) fruit called ripe or half-ripe or a red (ripe)
    fruit called unripe; a red fruit called half-ripe is right (red/green counts half-ripe as red)."""
    y, pred = np.asarray(y), np.asarray(pred)
    return ((y == UNRIPE) & np.isin(pred, [RIPE, HALF])) | ((y == RIPE) & (pred == UNRIPE))


def error_crops(clf, white_balance: str, feature_set: str, calibrated_pred: list[int]) -> list[dict]:  # noqa: ANN001
    """Every crop of the eight photos that ``clf`` (no calibration) or its leave-one-photo-out calibration
    (``calibrated_pred``, from :func:`calibrated`) gets wrong on the red/green axis (green called ripe or
    half-ripe, red called unripe): the photo, the crop's number in it, the box's size, the label, both
    predictions with the default's probabilities, and the foliage-relative log(R/G) and log(B/G) (medians of
    the whole crop and of its core) that tell the two classes apart under this light."""
    from p2ag.classification.features import COLOUR_DIM, QUANTILES, feature_dim
    from p2ag.io.coco import CocoDataset

    ex = source_set(feature_set)
    g = crops("grower", GROWER, white_balance, extracted=ex)
    F = g.features[ex]
    X = matrix(g, feature_set)
    P = clf.predict_proba_features(X)
    pred, cpred = P.argmax(1), np.asarray(calibrated_pred)
    wrong, cwrong = red_green_wrong(g.y, pred), red_green_wrong(g.y, cpred)
    nq, med = len(QUANTILES), len(QUANTILES) // 2
    rg, bg = COLOUR_DIM + 2 + med, COLOUR_DIM + 2 + nq + med  # foliage block: 2 means, then the quantiles of each ratio
    core = feature_dim("colour_foliage_texture")  # the core's foliage block follows the texture
    ds = CocoDataset.load(GROWER[0].annotations)
    boxes = [(im.file_name, k, a.bbox_xyxy) for im in ds.images for k, a in enumerate(ds.annotations(im.id))]
    out = []
    for i, (photo, k, box) in enumerate(boxes):
        if photo != g.groups[i]:
            raise SystemExit("the cached crops of the 8 photos are not in the annotation order: rerun with a fresh runs/led/")
        if not (wrong[i] or cwrong[i]):
            continue
        out.append({"photo": photo, "crop": k, "box_px": [round(float(box[2] - box[0])), round(float(box[3] - box[1]))],
                    "label": "green" if g.y[i] == UNRIPE else "red", "default": LABELS[pred[i]],
                    "p_default": [round(float(v), 2) for v in P[i]], "calibrated": LABELS[cpred[i]],
                    "rel_rg": round(float(F[i, rg]), 2), "rel_bg": round(float(F[i, bg]), 2),
                    "core_rel_rg": round(float(F[i, core + 2 + med]), 2), "core_rel_bg": round(float(F[i, core + 2 + nq + med]), 2)})
    green, red = g.y == UNRIPE, g.y == RIPE
    summary = {c: {"rel_rg_range": [round(float(F[sel, core + 2 + med].min()), 2), round(float(np.median(F[sel, core + 2 + med])), 2),
                                    round(float(F[sel, core + 2 + med].max()), 2)]} for c, sel in (("green", green), ("red", red))}
    v = crops("laboro_val", VAL["laboro_val"], white_balance, extracted=ex)
    for lab in ("ripe", "half_ripe", "unripe"):
        q = np.quantile(v.features[ex][v.y == LABELS.index(lab), core + 2 + med], [0.1, 0.5, 0.9])
        summary[f"laboro_val_{lab}"] = {"rel_rg_q10_50_90": [round(float(t), 2) for t in q]}
    return [{"summary": summary}] + out


def foliage_gate() -> dict:
    """Per data set, the untouched photos' foliage (the ``leaf`` estimate outside the fruit) as log(B/G),
    and the weight :func:`p2ag.colour.purple_weight` gives it (``shades_of_grey_leaf``: 0 = exactly
    ``shades_of_grey``): maximum and the photos with a weight above 0; the eight photos one by one."""
    from p2ag.classification.features import fruit_region
    from p2ag.colour import GRID_STRIDE, PURPLE_FOLIAGE, estimate_light, purple_weight
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.classification.data import split_function

    path = CACHE / "foliage_gate.json"
    if path.is_file():
        return json.loads(path.read_text())
    out = {"bounds": list(PURPLE_FOLIAGE), "sets": []}
    for name, (src, split, ok_ng) in {**TRAIN, **VAL, "grower": GROWER}.items():
        ds = CocoDataset.load(src.annotations, ok_ng=ok_ng)
        rule = split_function(ds)
        bgs, ws, names = [], [], []
        for im in ds.images:
            anns = ds.annotations(im.id)
            if not anns or (split != "all" and not src.whole and rule(im.file_name) != split):
                continue
            rgb = read_rgb(ds.image_path(im, src.images))
            masks = [ds.mask(a) for a in anns]
            boxes = np.array([a.bbox_xyxy for a in anns], np.float64).reshape(-1, 4)
            est = estimate_light(rgb, "leaf", fruit_region(rgb.shape[:2], masks, boxes, GRID_STRIDE))
            if est is None:
                continue
            bgs.append(float(np.log(est[2] / est[1])))
            ws.append(purple_weight(est))
            names.append(im.file_name)
        row = {"set": name, "photos": len(bgs), "max_bg": round(max(bgs), 3), "median_bg": round(float(np.median(bgs)), 3),
               "weighted": int(sum(w > 0 for w in ws))}
        if name == "grower":
            row["photo"] = {n: [round(b, 2), round(w, 2)] for n, b, w in sorted(zip(names, bgs, ws))}
        out["sets"].append(row)
        print(row, flush=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    return out


def ship(recipe: tuple[str, str, int, float | None], cached_copies: int, kinds: list[str]) -> list[dict]:
    """Train the shipped models with ``recipe`` and write src/p2ag/models/ripeness_{kind}.npz."""
    fs, wb, copies, q = recipe
    out = []
    for kind in kinds:
        clf, n = fit(kind, wb, copies, cached_copies, fs, q)
        res = val_scores(clf, wb, fs)
        clf.meta["validation"] = {k: v for k, v in res.items() if k != "grower_look"}
        clf.meta["validation"]["note"] = ("tuning data: the recipe was chosen on these val splits and on a look at the 8 LED photos "
                                          "(tomato-plant-factory-calib), which were never trained on")
        path = ROOT / "src" / "p2ag" / "models" / f"ripeness_{kind}.npz"
        nbytes = clf.save(path)
        out.append({"model": kind, "bytes": nbytes, "train_crops": n, "val": res})
        print(f"shipped {path} ({nbytes} bytes)", flush=True)
    return out


def _conf(c: list[list[int]]) -> str:
    return "green: " + " / ".join(str(v) for v in c[0]) + "; red: " + " / ".join(str(v) for v in c[1])


def _recipe_text(r: list) -> str:
    fs, wb, c = r[:3]
    q = r[3] if len(r) > 3 else None
    return f"{fs} / {wb} / {c} LED copies / " + ("no clipping" if q is None else f"clip quantile {q:g}")


def markdown(res: dict) -> str:
    from results_md import machine_description

    today, new = res["today"], res["default"]
    shipped = bool(res.get("shipped"))
    lines = [
        f"Measured by `benchmarks/bench_led.py` on {machine_description()}, shared with other jobs"
        + (f" ({res['load']})" if res.get("load") else "") + f", {res['date_utc']} UTC.",
        "",
        "**Which data is which.** Training: the Laboro train split + extra-640 + the OK/NG train split (and, where a row says",
        "so, copies of those photos under random simulated narrow-band LED light). Tuning: the Laboro val split (405 crops,",
        "untouched, under the simulated narrow-band LED `NARROW_BAND_LED` and under the `led_purple` gains) and the OK/NG val",
        "split (1001 crops), and the 8 photos of `tomato-plant-factory-calib` (167 boxes: 75 green -> unripe, 92 red -> ripe),",
        "which no default model is trained on but on which the recipe (feature set, white balance and the bounds of its",
        "foliage gate, clip quantile) was chosen among the rows of the tuning table: **default-model figures on them are",
        "tuning figures, not a held-out score**. The calibrated",
        "models' figures come from leave-one-photo-out cross-validation over the 8 photos (each photo scored by a model",
        "calibrated on the other 7, its strength chosen by an inner leave-one-photo-out over those 7), so no photo is scored",
        "by a model that saw it. The issue's targets are for 64 other photos of the same place, which are not here: they",
        "cannot be judged here.",
        "",
        "Grower's columns: exact (red = ripe, green = unripe), red/green (ripe or half-ripe counts as red), green fruit",
        "called ripe or half-ripe. Confusion: rows green / red, columns ripe / half_ripe / unripe / rotten.",
        "",
        "| model | data | exact | red/green | green called ripe or half-ripe | green called ripe | confusion |",
        "|---|---|---|---|---|---|---|",
    ]
    if not shipped:
        lines[-3:-3] = ["No model was shipped by this run (no `--ship`): the *shipped LR* rows are the file in `src/p2ag/models/` on"
                        " today's features, the *candidate* rows the `--default` recipe fitted again on them.", ""]
    before = "LR shipped before" if shipped else "shipped LR"
    rows = [(f"{before} (`{today['name']}`), no calibration", today["val"]["grower_look"], "8 photos (tuning)"),
            ("the same, `--calibrate` on the 8 photos", res["calibrated_today"], "leave-one-photo-out"),
            (f"{'new shipped default' if shipped else 'candidate'} `{new['name']}` ({_recipe_text(new['recipe'])}), no calibration",
             new["val"]["grower_look"], "8 photos (tuning)"),
            ("the same, `--calibrate` on the 8 photos", res["calibrated_default"], "leave-one-photo-out")]
    if res.get("also"):
        a = res["also"]
        rows += [(f"recipe `{a['name']}` ({_recipe_text(a['recipe'])}; not shipped), no calibration", a["val"]["grower_look"],
                  "8 photos (tuning)"),
                 ("the same, `--calibrate` on the 8 photos", a["calibrated"], "leave-one-photo-out")]
    for label, g, data in rows:
        lines.append(f"| {label} | {data} | {g['exact']:.3f} | {g['red_green']:.3f} | {g['green_called_red']} of {g['green']} "
                     f"({100 * g['green_called_red_share']:.0f} %) | {g['green_called_ripe']} | {_conf(g['confusion'])} |")
    for label, g in ((f"`{new['name']}`, no calibration (8 photos, tuning)", new["val"]["grower_look"]),
                     (f"`{new['name']}` after `--calibrate` (leave-one-photo-out)", res["calibrated_default"])):
        c = g["confusion"]
        lines += ["", f"Confusion, {label}:", "", "| true \\ predicted | ripe | half_ripe | unripe | rotten |", "|---|---|---|---|---|",
                  "| green (unripe) | " + " | ".join(str(v) for v in c[0]) + " |", "| red (ripe) | " + " | ".join(str(v) for v in c[1]) + " |"]
    tv, nv = today["val"], new["val"]
    d_lab = nv["laboro_val_none"]["accuracy"] - tv["laboro_val_none"]["accuracy"]
    d_rg = nv["laboro_val_none"]["red_green"] - tv["laboro_val_none"]["red_green"]
    d_ok = nv["okng_val"]["accuracy"] - tv["okng_val"]["accuracy"]
    within = min(d_lab, d_rg, d_ok) >= -0.01
    lines += ["", f"**{'What was shipped' if shipped else 'The candidate'}.** `{new['name']}` ({_recipe_text(new['recipe'])},"
              f" {new.get('bytes', '-')} bytes) against the {before}: Laboro val accuracy {tv['laboro_val_none']['accuracy']:.3f} ->"
              f" {nv['laboro_val_none']['accuracy']:.3f}, Laboro val red/green {tv['laboro_val_none']['red_green']:.3f} ->"
              f" {nv['laboro_val_none']['red_green']:.3f}, OK/NG val accuracy {tv['okng_val']['accuracy']:.3f} -> {nv['okng_val']['accuracy']:.3f}"
              f" ({'every one within a point or better' if within else 'NOT within a point'}); on the 8 photos red/green"
              f" {tv['grower_look']['red_green']:.3f} -> {nv['grower_look']['red_green']:.3f}, green called ripe or half-ripe"
              f" {tv['grower_look']['green_called_red']} -> {nv['grower_look']['green_called_red']} of {nv['grower_look']['green']}."
              + (" It is shipped as `src/p2ag/models/ripeness_lr.npz` (" + ", ".join(f"{s['model']} {s['bytes']} bytes" for s in res["shipped"])
                 + "); the SVM and kNN files were not retrained." if shipped else " Not shipped.")]
    for label, cd in [("the new default" if shipped else "the candidate", res["calibrated_default"])] + (
            [(f"`{res['also']['name']}`", res["also"]["calibrated"])] if res.get("also") else []):
        lines += ["", f"Calibration of {label}: strengths chosen per left-out photo (inner cross-validation): "
                  + ", ".join(f"{k} {v:g}" for k, v in cd["strengths"].items())
                  + f"; on all 8 photos: {cd['strength_all_photos']:g}. CPU time of one calibration's strength search and fit"
                  f" (8 photos, features already computed): {cd['one_calibration_cpu_s']} s."]
    if res.get("also"):
        av = res["also"]["val"]
        lines += ["", f"`{res['also']['name']}` on the tuning splits: Laboro val accuracy {av['laboro_val_none']['accuracy']:.3f}, red/green"
                  f" {av['laboro_val_none']['red_green']:.3f}, OK/NG val {av['okng_val']['accuracy']:.3f}: more than a point below the LR"
                  " shipped before on Laboro, so not a default."]
    if res.get("strength_rules"):
        lines += ["", "**The calibration's strength rule** (since 2026-12-21 evening; `--strength-rules`, measured after the run above,"
                  " the same day; nested leave-one-photo-out on the 8 photos, so the rule was chosen on them: tuning): `choose_strength`"
                  " takes the largest strength whose leave-one-photo-out class-balanced accuracy is within one crop of the largest"
                  " class of the best (before: the best, ties to the larger). On seven photos a smaller strength that wins by one"
                  " crop is no evidence that the crops should be trusted more, and a smaller strength is a model further from the"
                  " base (a log-loss criterion was also tried while exploring: it chose strengths of 0.01-100 and did worse; not"
                  " kept, not measured by this script).", "",
                  "| model | rule | exact | red/green | green called ripe or half-ripe | confusion | strengths per left-out photo |",
                  "|---|---|---|---|---|---|---|"]
        for r in res["strength_rules"]:
            for key, label in (("best", "best score (before)"), ("within_one_crop", "within one crop (now)")):
                c = r[key]
                lines.append(f"| `{Path(r['model']).name}` (`{r['name']}`) | {label} | {c['exact']:.3f} | {c['red_green']:.3f} |"
                             f" {c['green_called_red']} of {c['green']} | {_conf(c['confusion'])} |"
                             f" {', '.join(f'{v:g}' for v in c['strengths'].values())} |")
        sr = res["strength_rules"]
        lines += ["", "Reading: the rule and the features were chosen together, and each moves the figures by one or two crops of 167,"
                  " which on eight photos is within what another eight photos could change:"
                  + " " + "; ".join(f"`{r['name']}` {r['best']['exact']:.3f} -> {r['within_one_crop']['exact']:.3f}"
                              f" (green called ripe {r['best']['green_called_red']} -> {r['within_one_crop']['green_called_red']})" for r in sr)
                  + " (best score -> within one crop). The rule costs the LR before one crop; with the new LR it keeps"
                  " two folds nearer the base (0385: 300 instead of 100; 0333: 1000 instead of 300) and two green crops fewer are called ripe."]
    if res.get("error_crops"):
        summ, rows_e = res["error_crops"][0]["summary"], res["error_crops"][1:]
        lines += ["", f"**Every crop of the 8 photos that `{today['name']}` gets wrong on the red/green axis**, without calibration"
                  " (default) or after it (calibrated, leave-one-photo-out): crop = the box's number in its photo (annotation order);"
                  " p = the default's probabilities ripe / half_ripe / unripe / rotten; rel = the median over the crop (core: over its"
                  " centre, `features.core_mask`) of log(R/G) and log(B/G) in linear RGB minus the photo's foliage's, the"
                  " light-strength-free numbers of `colour_foliage_core_texture`:", "",
                  "| photo | crop | box (px) | label | default | p | calibrated | rel log(R/G), log(B/G) | core rel |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for e in rows_e:
            lines.append(f"| {e['photo']} | {e['crop']} | {e['box_px'][0]} x {e['box_px'][1]} | {e['label']} | {e['default']} |"
                         f" {' / '.join(f'{v:.2f}' for v in e['p_default'])} | {e['calibrated']} | {e['rel_rg']:+.2f}, {e['rel_bg']:+.2f} |"
                         f" {e['core_rel_rg']:+.2f}, {e['core_rel_bg']:+.2f} |")
        fmt3 = lambda v: " / ".join(f"{t:+.2f}" for t in v)  # noqa: E731
        lines += ["", "The core's relative log(R/G) over all crops (minimum / median / maximum): green "
                  + fmt3(summ["green"]["rel_rg_range"]) + ", red " + fmt3(summ["red"]["rel_rg_range"])
                  + "; on the Laboro val masks (10 / 50 / 90 % quantiles) ripe " + fmt3(summ["laboro_val_ripe"]["rel_rg_q10_50_90"])
                  + ", half-ripe " + fmt3(summ["laboro_val_half_ripe"]["rel_rg_q10_50_90"]) + ", unripe "
                  + fmt3(summ["laboro_val_unripe"]["rel_rg_q10_50_90"]) + "."]
        if res.get("looked_at"):
            lines += ["", res["looked_at"]]
    if res.get("calibration_variants"):
        cv = res["calibration_variants"]
        ref = cv["rows"][0]["pred"]
        lines += ["", f"**Calibration variants** (`--calibration-variants`, `{cv['name']}`, measured after the run above, the same day;"
                  " nested leave-one-photo-out on the 8 photos, as above: tuning; changed = predictions that differ from the calibration as shipped, of 167):", "",
                  "| calibration | exact | red/green | green called ripe | confusion | changed | strengths per left-out photo |",
                  "|---|---|---|---|---|---|---|"]
        for r in cv["rows"]:
            lines.append(f"| {r['variant']} | {r['exact']:.3f} | {r['red_green']:.3f} | {r['green_called_ripe']} of {r['green']} |"
                         f" {_conf(r['confusion'])} | {sum(a != b for a, b in zip(r['pred'], ref))} |"
                         f" {', '.join(f'{v:g}' for v in r['strengths'].values())} |")
    if res.get("default") and res.get("calibrated_default") and not res.get("error_crops"):  # the look of 2026-12-21 (older JSON)
        lines += ["", "**The green fruit the new default still calls ripe or half-ripe, looked at one by one** (2026-12-21 evening,"
                  " crops of their boxes before and after the white balance; not a measurement): in 0273 (the strongest cast) one"
                  " behind a stem (half-ripe), one mostly hidden by its calyx and hairy stems (ripe) and one whose box is half"
                  " covered by a red neighbour (ripe: the neighbour reaches the box's centre, so the core does not help); in 0333,"
                  " 0385 and 0161 a pale yellow-green to yellow fruit called half-ripe (0385's looks yellow-orange: a turning fruit"
                  " labelled green). Half of them are arguably labels of a colour between the two classes, which a red/green data"
                  " set cannot name."]
    if res.get("default") and res.get("calibrated_default"):
        g, c = (res["default"]["val"]["grower_look"], res["calibrated_default"]) if shipped else \
            (today["val"]["grower_look"], res["calibrated_today"])
        met = lambda ok: "met" if ok else "missed"  # noqa: E731
        lines += ["", "**The issue's targets, as far as these 8 photos can tell** (they are for 64 other photos; the default's figures"
                  f" here are tuning figures; `{new['name'] if shipped else today['name']}`, shipped): default red/green >= 0.90: " + f"{g['red_green']:.3f} ({met(g['red_green'] >= 0.90)});"
                  f" default green called ripe or half-ripe <= 5 %: {100 * g['green_called_red_share']:.0f} %"
                  f" ({met(g['green_called_red_share'] <= 0.05)}); calibrated red/green >= 0.97: {c['red_green']:.3f}"
                  f" ({met(c['red_green'] >= 0.97)}); calibrated exact >= 0.95: {c['exact']:.3f} ({met(c['exact'] >= 0.95)});"
                  f" calibrated green called ripe or half-ripe <= 1 %: {100 * c['green_called_red_share']:.1f} %"
                  f" ({met(c['green_called_red_share'] <= 0.01)})."]
    if res.get("command_s"):
        lines += ["", f"The whole command `p2ag train classifier --calibrate` on the 8 photos with the shipped default (features"
                  f" included): {res['command_s']} s wall on the loaded machine."]
    if res.get("speed"):
        lines += ["", "Speed (measured after the run above, the same day; `--speed`: `RipenessClassifier.predict` on 12 Laboro val photos with their masks, best of 3, the loaded"
                  " machine): " + "; ".join(f"`{r['name']}` {r['ms_per_photo']} ms per photo ({r['ms_per_fruit']} per fruit)"
                                            for r in res["speed"]) + ". One run, under a load average of about 9 (uptime); under such load repeated runs of the"
                  " same pair differ by a third (the model card has three)."]
    if res.get("sim_check"):
        lines += ["", "On frames of the simulator (measured after the run above, the same day; `--sim`: 6 plants `p2ag simulate --seed 9100 --viewpoints quarter-sphere`, the"
                  " labelled masks; the simulator has its own model, `ripeness_simcam_lr.npz`): "
                  + "; ".join(f"`{Path(r['model']).name}` (`{r['name']}`) accuracy {r['accuracy']:.3f}, red/green {r['red_green']:.3f},"
                              f" ripe recall {r['ripe_recall']:.3f}" for r in res["sim_check"]) + f" ({res['sim_check'][0]['crops']} crops)."]
    lines += ["", "**Tuning figures** (LR; Laboro val accuracy untouched / under the simulated narrow-band LED / under `led_purple`,",
              "Laboro val red/green, red/green under the narrow-band LED, OK/NG val accuracy; then the 8 photos):", "",
              "| features | white balance | LED copies | clip quantile | Laboro | Laboro red/green | Laboro nbLED | Laboro purple | nbLED red/green | OK/NG | bytes | 8 photos exact | 8 photos red/green | green called red |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    shipped_row = {"features": f"{'shipped before' if shipped else 'shipped'} (`{today['name']}`)", "white_balance": "-", "copies": 0,
                   "clip": "-" if not today.get("clips") else "yes", "bytes": today.get("bytes", "-"), "val": tv}
    for r in [shipped_row] + res["runs"]:
        v = r["val"]
        g = v["grower_look"]
        clip = r.get("clip")
        lines.append(f"| {r['features']} | {r['white_balance']} | {r['copies']} | {'-' if clip is None else clip} | "
                     f"{v['laboro_val_none']['accuracy']:.3f} | {v['laboro_val_none']['red_green']:.3f} | "
                     f"{v['laboro_val_narrow_band_led']['accuracy']:.3f} | {v['laboro_val_led_purple']['accuracy']:.3f} | "
                     f"{v['laboro_val_narrow_band_led']['red_green']:.3f} | {v['okng_val']['accuracy']:.3f} | {r['bytes']} | "
                     f"{g['exact']:.3f} | {g['red_green']:.3f} | {g['green_called_red']} of {g['green']} |")
    lines += ["", "*colour_foliage_core_texture* (new 2026-12-21 evening): `colour_foliage_texture` plus its 36 foliage-relative"
              " numbers once more over the crop's core (the mask's pixels at least 0.4 of the largest distance from its edge: for a"
              " round fruit the inner disc of 0.6 its radius, about a third of its area; `features.core_mask`). Why: the 8 photos,"
              " like OK/NG, have boxes, not masks, and a box's inscribed ellipse holds at its rim what the box caught besides the"
              " fruit (stems, leaves, a red neighbour over a green fruit); the centre of the box is the fruit. 0.4 was set, not"
              " tuned (one value tried). Two more variants were tried in an exploration that is not kept (no figures here): the"
              " core's 98 colour statistics as well, or instead of its 36 foliage numbers; the smaller set was shipped. The same share of the mask is used on Laboro's masks, so the change is the same on every"
              " set and shows on the two that are not LED light (Laboro val, OK/NG val, in the table above)."]
    lines += ["", "Measured before (2026-12-16 16:48 UTC, this section at commit 6382f2c; not rerun): copies of the training photos"
              " under the simulated narrow-band LED light, and the `leaf` white balance for every feature set, lost 1.7-4.2 points"
              " of Laboro val accuracy; `chroma_texture` without copies kept Laboro but did worse on the 8 photos (red/green"
              " 0.731)."]
    lines += ["", "Levers: *clip quantile* q: every standardised feature is clipped to its q and 1 - q quantiles over the",
              "training crops, in training and at predict time (model format v3); *colour_foliage_texture*: colour_texture plus",
              "36 numbers of the fruit's colour relative to the photo's own foliage (log ratios minus the foliage's, their",
              "quantiles and joint histogram; `src/p2ag/classification/features.py`)."]
    if res.get("foliage_gate"):
        fg = res["foliage_gate"]
        lo, hi = fg["bounds"]
        lines += ["", f"**The foliage gate of `shades_of_grey_leaf`** (`p2ag.colour.purple_weight`): the untouched photo's foliage (the `leaf`"
                  f" estimate outside the fruit) as log(B/G); the balance is `shades_of_grey` while it is at most {lo:g} and turns into"
                  f" `leaf` by {hi:g} (weight w from 0 to 1). Every photo of every set:", "",
                  "| set | photos | foliage log(B/G), median | maximum | photos with w > 0 |", "|---|---|---|---|---|"]
        for r in fg["sets"]:
            lines.append(f"| {r['set']} | {r['photos']} | {r['median_bg']:+.2f} | {r['max_bg']:+.2f} | {r['weighted']} |")
        gp = next(r for r in fg["sets"] if r["set"] == "grower")["photo"]
        lines += ["", "The 8 LED photos (foliage log(B/G), w): " + ", ".join(f"{k} {v[0]:+.2f} ({v[1]:.2f})" for k, v in gp.items()) + "."]
    pp_t, pp_n = res["calibrated_today"].get("per_photo"), res["calibrated_default"].get("per_photo")
    if pp_t and pp_n:
        gpp = res["diagnosis"].get("green_per_photo", {})
        lines += ["", "**Why the calibration did not close the gap before.** Green fruit called ripe or half-ripe, per left-out photo"
                  " (leave-one-photo-out), `" + today["name"] + "`" + ("" if shipped else " (shipped)") + " / `" + new["name"] + "`"
                  + ("" if shipped else " (the candidate)") + " (green fruit in the photo): "
                  + ", ".join(f"{k} {pp_t[k]} / {pp_n[k]} ({gpp.get(k, '-')})" for k in pp_t) + "."]
    for d, who in [(res["diagnosis"], "" if shipped else ", shipped")] + (
            [(res["diagnosis_default"], "" if shipped else ", the candidate")] if res.get("diagnosis_default") else []):
        lines += ["", f"**Diagnosis** (`{d.get('name', today['name'])}`{who}, no calibration, on the {d['green']} green fruit of the 8 photos,"
                  f" {d['green_called_red']} of them called ripe or half-ripe"
                  + (", per photo " + ", ".join(f"{k} {v}" for k, v in d["per_photo"].items()) if d.get("per_photo") else "")
                  + "): the features that push those crops towards ripe / half-ripe most (LR weight",
                  "difference times the standardised feature's distance from the Laboro val green crops' mean; z = standardised",
                  "value, mean over those crops):", "", "| feature | push | z (these crops) | z (Laboro val green) |", "|---|---|---|---|"]
        for t in d["top"]:
            lines.append(f"| {t['feature']} | {t['push']} | {t['z_grower_bad']} | {t['z_laboro_green']} |")
    fg = res.get("foliage_gate") or {"sets": [], "bounds": [0.2, 0.6]}
    gp = next((r.get("photo", {}) for r in fg["sets"] if r["set"] == "grower"), {})
    others = [r for r in fg["sets"] if r["set"] != "grower"]
    n_purple = sum(v[0] > 0 for v in gp.values())
    n_gated = sum(v[1] > 0 for v in gp.values())
    lines += ["", f"Reading: under this light the foliage itself reads blue-purple (the gate table: log(B/G) above 0 on {n_purple} of the"
              f" {len(gp)} photos, above the gate's start {fg['bounds'][0]:g} on {n_gated}; on the {sum(r['photos'] for r in others)} Laboro and"
              f" OK/NG photos at most {max((r['max_bg'] for r in others), default=float('nan')):+.2f}, an OK/NG floor, so none of them is"
              " touched: their features, and the Laboro / OK/NG figures, are exactly those of `shades_of_grey`)."
              " `shades_of_grey` balances on the brightest pixels (the lamps' glare, the white walls), which leaves a green"
              " fruit pale lavender-grey: its pixels land in hue bins and Lab a-b cells that Laboro fruit never reach (the"
              " diagnosis tables: saturation bin 0, the 280-300 degree hue bin and an a-b cell far out; the LR before"
              " 2026-12-16 was pushed mostly by an a-b cell at z = 79 and the 240-300 degree hue bins at z = 62-76, this"
              " section at commit 398440c). That look differs from photo to photo with the cast's strength, so a calibration"
              " on seven photos does not learn the eighth's (the per-photo counts: the errors are photo 0273's, the"
              " strongest cast). Balanced on the foliage instead, a green fruit is green again in every photo and a"
              " calibration on seven photos carries over to the eighth: that is why the `leaf` recipe calibrated so much"
              " better (measured 2026-12-16, this section at commit 398440c: `lr-colour_texture-leaf` calibrated"
              " leave-one-photo-out exact 0.940, 2 of 75 green called ripe, but Laboro val 0.881, 3.3 points down, since"
              " balancing every photo on its foliage blurs the hue that tells ripe from half-ripe). `shades_of_grey_leaf`"
              " balances on the foliage only where the foliage reads purple, so the default keeps both. What is left"
              " without calibration is mostly green fruit called half-ripe (the confusion above); after calibration (a"
              " ripe/unripe model) the errors left were looked at one by one (crops of the boxes): boxes mostly filled by"
              " stems and leaves or overlapping a red neighbour, labelled green, and yellow-orange fruit labelled red."]
    if not res.get("gate_sweep"):
        lines += ["", "**Choosing the gate's bounds** (tuning, on the 8 photos, `--gate-sweep`): measured 2026-12-21 with the LR"
                  " `lr-colour_foliage_texture-shades_of_grey_leaf`, not rerun here (the table is this section at commit c758786):"
                  " 0.2 .. 0.6 gave the best default of the bounds tried, and its start lies 0.17 above every Laboro and OK/NG photo."]
    if res.get("gate_sweep"):
        gs = res["gate_sweep"]
        lines += ["", f"**Choosing the gate's bounds** (tuning, on the 8 photos; `--gate-sweep`, the shipped LR `{gs['name']}`, figures"
                  " without calibration and after it, nested leave-one-photo-out as above):", "",
                  "| gate from .. to (foliage log(B/G)) | red/green | green called ripe or half-ripe | calibrated exact | calibrated red/green | calibrated: green called ripe |",
                  "|---|---|---|---|---|---|"]
        for r in gs["rows"]:
            d, c = r["default"], r["calibrated"]
            lines.append(f"| {r['bounds'][0]:g} .. {r['bounds'][1]:g} | {d['red_green']:.3f} | {d['green_called_red']} of {d['green']} |"
                         f" {c['exact']:.3f} | {c['red_green']:.3f} | {c['green_called_red']} of {c['green']} |")
        lines += ["", "0.2 .. 0.6 was shipped: the best default of those tried (0.3 .. 0.8 gives the same), calibrated within a crop of"
                  " the best, and its start lies 0.17 above every Laboro and OK/NG photo (the gate table)."]
    lines += ["", "Also measured (2026-12-21, `bench_led.py --copies 1 --recipes colour_foliage_texture:shades_of_grey_leaf:1:0.001"
              " --no-results` at commit c7d237f, gate 0 .. 0.25): one copy of every training photo under a random simulated"
              " narrow-band LED light costs 2.7 points on Laboro val (0.901) and 2.7 on OK/NG (0.905) and does worse on the 8"
              " photos (red/green 0.868, 19 of 75 green called ripe or half-ripe): the simulated light (the colour table below)"
              " pulls red fruit towards the foliage (ripe - foliage log(R/G) +0.94) where the real light does not (+1.65)."]
    lines += ["", "**The simulated light against the photos**: median over crops of each crop's median log(R/G) and log(B/G) in",
              "linear RGB after the shades-of-grey white balance (so that the simulated light can be compared with the real one as it was measured before), and the foliage's (the `leaf` estimate of the balanced",
              "photo, median over photos). Picture: `out/bench/led_simulated_vs_real.jpg`, written by this benchmark (it is made of dataset photos, so it stays out of the repository)",
              "(a Laboro val photo as it is, under the simulated narrow-band LED, under the `led_purple` gains; three of the 8 photos).", "",
              "| set | ripe | half_ripe | unripe (green) | foliage | green - foliage | ripe - foliage |", "|---|---|---|---|---|---|---|"]
    fmt = lambda v: "-" if v is None else f"{v[0]:+.2f}, {v[1]:+.2f}"  # noqa: E731
    for row in res["colour_table"]:
        f = row["foliage"]
        rel = lambda v: None if v is None else [v[0] - f[0], v[1] - f[1]]  # noqa: E731
        lines.append(f"| {row['set']} | {fmt(row['ripe'])} | {fmt(row['half_ripe'])} | {fmt(row['unripe'])} | {fmt(f)} | "
                     f"{fmt(rel(row['unripe']))} | {fmt(rel(row['ripe']))} |")
    return "\n".join(lines)


def time_command(white_balance: str) -> float:
    """Wall seconds of ``p2ag train classifier --calibrate`` on the eight photos (features included)."""
    import os
    import subprocess
    import tempfile

    src = GROWER[0]
    with tempfile.TemporaryDirectory() as d:
        t = time.time()
        subprocess.run([sys.executable, "-m", "p2ag.cli", "train", "classifier", "--calibrate", f"{src.annotations}:{src.images}",
                        "--out", str(Path(d) / "mine.npz")], check=True, env=dict(os.environ, PYTHONPATH=str(ROOT / "src")))
        return round(time.time() - t, 1)


def speed(paths: list[Path], photos: int = 12, repeats: int = 3) -> list[dict]:
    """``RipenessClassifier.predict`` (white balance, foliage reference, features, model) on the first
    ``photos`` Laboro val photos with their ground-truth masks: best of ``repeats``, ms per photo and per fruit."""
    from p2ag.classification import RipenessClassifier
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.io.splits import laboro_split
    from p2ag.types import Instances

    src = VAL["laboro_val"][0]
    ds = CocoDataset.load(src.annotations)
    scenes = []
    for im in [i for i in ds.images if laboro_split(i.file_name) == "val" and ds.annotations(i.id)][:photos]:
        masks = np.stack([ds.mask(a) for a in ds.annotations(im.id)])
        scenes.append((read_rgb(ds.image_path(im, src.images)), Instances.from_masks(masks)))
    fruit = sum(len(inst) for _, inst in scenes)
    out = []
    for path in paths:
        clf = RipenessClassifier.load(path)
        clf.predict(*scenes[0])  # warm-up (OpenCV tables)
        best = min(_timed(lambda: [clf.predict(rgb, inst) for rgb, inst in scenes]) for _ in range(repeats))
        out.append({"model": str(path), "name": clf.name, "photos": len(scenes), "fruit": fruit,
                    "ms_per_photo": round(1000 * best / len(scenes), 1), "ms_per_fruit": round(1000 * best / fruit, 2)})
        print(out[-1], flush=True)
    (CACHE / "speed.json").write_text(json.dumps(out, indent=1))
    return out


def sim_check(paths: list[Path], plants: int = 6, seed: int = 9100) -> list[dict]:
    """Accuracy of these models on a simulated dataset (``p2ag simulate --viewpoints quarter-sphere``,
    other plants than any training set's; the labelled masks): the real-photo defaults on frames of
    the simulator, which has its own model (ripeness_simcam_lr.npz)."""
    from bench_classification import simulate

    from p2ag.classification import RipenessClassifier
    from p2ag.classification.evaluate import metrics

    data = simulate(ROOT / "out" / "bench" / f"sim_qs_{seed}_{plants}", plants, seed, "quarter-sphere")
    out = []
    for path in paths:
        clf = RipenessClassifier.load(path)
        cs = load_crops(Source(data / "annotations.json", data), [clf.feature_set], white_balance=clf.white_balance)
        pred = clf.predict_proba_features(cs.features[clf.feature_set]).argmax(1)
        m = metrics(cs.y, pred)
        out.append({"model": str(path), "name": clf.name, "crops": len(cs), "accuracy": m["accuracy"], "red_green": red_green(cs.y, pred),
                    "ripe_recall": round(float((pred[cs.y == RIPE] == RIPE).mean()), 4)})
        print(out[-1], flush=True)
    (CACHE / "sim_check.json").write_text(json.dumps(out, indent=1))
    return out


def gate_sweep(model: Path, bounds: list[tuple[float, float]]) -> list[dict]:
    """The foliage gate's bounds (:data:`p2ag.colour.PURPLE_FOLIAGE`) tried on the eight photos with one LR
    (its white balance set to ``shades_of_grey_leaf``): the figures without calibration and after it
    (nested leave-one-photo-out, as :func:`calibrated`), per pair of bounds. Tuning: the bounds are chosen here."""
    import dataclasses

    import p2ag.colour as colour
    from p2ag.classification import RipenessClassifier
    from p2ag.classification.train import calibrate, choose_strength

    base = dataclasses.replace(RipenessClassifier.load(model), white_balance="shades_of_grey_leaf")
    src = GROWER[0]
    out = []
    saved = colour.PURPLE_FOLIAGE
    try:
        for lo, hi in bounds:
            colour.PURPLE_FOLIAGE = (lo, hi)
            g = load_crops(src, [base.feature_set], white_balance="shades_of_grey_leaf")
            X, y, photos = g.features[base.feature_set], g.y, np.array(g.groups)
            pred = np.zeros(y.size, np.int64)
            for p in np.unique(photos):
                train = photos != p
                st, _ = choose_strength(base, X[train], y[train], photos[train])
                pred[~train] = calibrate(base, X[train], y[train], strength=st).predict_proba_features(X[~train]).argmax(1)
            out.append({"bounds": [lo, hi], "default": grower_scores(y, base.predict_proba_features(X).argmax(1)),
                        "calibrated": grower_scores(y, pred)})
            d, c = out[-1]["default"], out[-1]["calibrated"]
            print(f"gate {lo:g}..{hi:g}: default rg {d['red_green']:.3f} green->red {d['green_called_red']} | calibrated exact "
                  f"{c['exact']:.3f} rg {c['red_green']:.3f} green->red {c['green_called_red']}", flush=True)
    finally:
        colour.PURPLE_FOLIAGE = saved
    CACHE.mkdir(parents=True, exist_ok=True)
    (CACHE / "gate_sweep.json").write_text(json.dumps({"model": str(model), "name": base.name, "rows": out}, indent=1))
    return out


def strength_rules(paths: list[Path]) -> list[dict]:
    """Nested leave-one-photo-out calibration (:func:`calibrated`) of these LR files on the eight photos under both
    rules of :func:`p2ag.classification.train.choose_strength`: the best score (ties to the larger strength, the rule
    before 2026-12-21 evening) and the largest strength within one crop of the best (the rule since). Tuning: the rule
    was chosen here."""
    from p2ag.classification import RipenessClassifier

    out = []
    for path in paths:
        clf = RipenessClassifier.load(path)
        row = {"model": str(path), "name": clf.name}
        for key, one in (("best", False), ("within_one_crop", True)):
            c = calibrated(clf, clf.white_balance, clf.feature_set, within_one_crop=one)
            row[key] = {k: c[k] for k in ("exact", "red_green", "green_called_red", "green", "green_called_ripe", "confusion", "strengths")}
        out.append(row)
        print(row, flush=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    (CACHE / "strength_rules.json").write_text(json.dumps(out, indent=1))
    return out


def calibration_variants(path: Path) -> list[dict]:
    """Variants of the calibration of one LR on the eight photos, each scored by nested leave-one-photo-out
    (:func:`calibrated`): as shipped; the green (unripe) crops weighted 2x and 4x in the calibration's
    cross-entropy (a harvester must not pick green fruit: the class-balanced weights of
    :func:`p2ag.classification.train.balanced_weights`, green's times the factor, swapped in for the run); the
    red (ripe) row pulled towards the mean of the base's ripe and half-ripe rows instead of its ripe row (the
    red fruit the base calls half-ripe lose that row in a red/green calibration). Tuning: explored here, on the
    8 photos (runs/led/calibration_variants.json)."""
    import dataclasses

    import p2ag.classification.train as train
    from p2ag.classification import RipenessClassifier

    clf = RipenessClassifier.load(path)
    k = clf.classes.tolist()
    W, b = clf.params["coef"].astype(np.float64), clf.params["intercept"].astype(np.float64)
    mean_row = dataclasses.replace(clf, params={**clf.params,
                                               "coef": np.where(np.arange(len(k))[:, None] == k.index(RIPE), (W[k.index(RIPE)] + W[k.index(HALF)]) / 2, W),
                                               "intercept": np.where(np.arange(len(k)) == k.index(RIPE), (b[k.index(RIPE)] + b[k.index(HALF)]) / 2, b)})
    plain = train.balanced_weights
    out = []
    for name, base, green_factor in (("as shipped", clf, 1.0), ("green crops weighted 2x", clf, 2.0), ("green crops weighted 4x", clf, 4.0),
                                     ("red row from the mean of ripe and half-ripe", mean_row, 1.0)):
        # in a red/green calibration the fit's labels index [ripe, unripe]: 1 = green
        train.balanced_weights = (plain if green_factor == 1.0 else
                                  (lambda yi, groups=None, f=green_factor: plain(yi, groups) * np.where(np.asarray(yi) == 1, f, 1.0)))
        try:
            c = calibrated(base, clf.white_balance, clf.feature_set)
        finally:
            train.balanced_weights = plain
        out.append({"variant": name, **{key: c[key] for key in ("exact", "red_green", "green_called_red", "green", "green_called_ripe",
                                                                  "confusion", "strengths")}, "pred": c["pred"]})
        print({key: v for key, v in out[-1].items() if key != "pred"}, flush=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    (CACHE / "calibration_variants.json").write_text(json.dumps({"model": str(path), "name": clf.name, "rows": out}, indent=1))
    return out


def mask_crops(clf, model: Path | None, min_iou: float) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """Features of the 8 photos' crops as ``p2ag run`` would cut them: each labelled box takes the mask of the
    YOLACT detection (``model``, None = the shipped one, at its own threshold) whose box overlaps it most, cut
    to the box, where the overlap (box IoU) is at least ``min_iou`` and 30 pixels are left; the other boxes keep
    the inscribed ellipse of :func:`crops`. The white balance and the foliage reference are those of
    :func:`crops` (from the labelled boxes). Returns the features (in the annotation order of :func:`crops`) and
    which crops took a mask."""
    from p2ag.classification.features import balanced_image, foliage_reference, fruit_features
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.segmentation import make_segmenter
    from p2ag.segmentation.yolact.boxes import box_iou

    seg = make_segmenter("yolact", model)
    src = GROWER[0]
    ds = CocoDataset.load(src.annotations)
    X, took = [], []
    for im in ds.images:
        anns = ds.annotations(im.id)
        if not anns:
            continue
        rgb = read_rgb(ds.image_path(im, src.images))
        inst = seg.segment(rgb)
        masks = [ds.mask(a) for a in anns]
        boxes = np.array([a.bbox_xyxy for a in anns], np.float64).reshape(-1, 4)
        bal = balanced_image(rgb, clf.white_balance, masks, boxes)
        ref = foliage_reference(bal, masks, boxes)
        ious = box_iou(boxes, np.asarray(inst.boxes, np.float64).reshape(-1, 4))  # (labelled boxes, detections)
        for a, row in zip(anns, ious):
            m = None
            if row.size and row.max() >= min_iou:
                x0, y0, x1, y1 = (int(round(v)) for v in a.bbox_xyxy)
                inside = np.zeros(rgb.shape[:2], bool)
                inside[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)] = True
                m = inst.masks[int(np.argmax(row))] & inside
                if m.sum() < 30:
                    m = None
            took.append(m is not None)
            X.append(fruit_features(bal, m, a.bbox_xyxy, clf.feature_set, ref))
    return np.asarray(X, np.float32), np.asarray(took, bool)


def segmenter_masks(path: Path, models: list[str], min_ious: tuple[float, ...] = (0.3, 0.5)) -> list[dict]:
    """The shipped LR on the 8 photos with the segmenter's masks inside the labelled boxes (:func:`mask_crops`)
    instead of the boxes' ellipses: without calibration, and calibrated by nested leave-one-photo-out (as
    :func:`calibrated`) on the mask crops, and on the ellipse crops but scored on the mask crops (``p2ag run``
    classifies masks, while ``--calibrate`` fits on the labelled boxes). A look at what the boxes' stems, calyces
    and neighbours cost (the 8 photos are tuning data); runs/led/segmenter_masks.json."""
    from p2ag.classification import RipenessClassifier
    from p2ag.classification.train import calibrate, choose_strength

    clf = RipenessClassifier.load(path)
    g = crops("grower", GROWER, clf.white_balance, extracted=source_set(clf.feature_set))
    XE, y, photos = matrix(g, clf.feature_set), g.y, np.array(g.groups)

    def nested(Xfit: np.ndarray, Xscore: np.ndarray) -> np.ndarray:
        pred = np.zeros(y.size, np.int64)
        for p in np.unique(photos):
            tr = photos != p
            st, _ = choose_strength(clf, Xfit[tr], y[tr], photos[tr])
            pred[~tr] = calibrate(clf, Xfit[tr], y[tr], strength=st).predict_proba_features(Xscore[~tr]).argmax(1)
        return pred

    keys = ("exact", "red_green", "green_called_red", "green", "green_called_ripe", "confusion")
    out = [{"crops": "boxes' ellipses (as shipped)", "masks_taken": 0,
            "default": {k: v for k, v in grower_scores(y, clf.predict_proba_features(XE).argmax(1)).items() if k in keys},
            "calibrated": {k: v for k, v in grower_scores(y, nested(XE, XE)).items() if k in keys}}]
    for model in models:
        for iou in min_ious:
            XM, took = mask_crops(clf, None if model == "default" else Path(model), iou)
            out.append({"crops": f"masks of {Path(model).name if model != 'default' else 'yolact_tomato.onnx'}, box IoU >= {iou}",
                        "masks_taken": int(took.sum()),
                        "default": {k: v for k, v in grower_scores(y, clf.predict_proba_features(XM).argmax(1)).items() if k in keys},
                        "calibrated": {k: v for k, v in grower_scores(y, nested(XM, XM)).items() if k in keys},
                        "calibrated_on_ellipses": {k: v for k, v in grower_scores(y, nested(XE, XM)).items() if k in keys}})
            print(out[-1], flush=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    (CACHE / "segmenter_masks.json").write_text(json.dumps({"model": str(path), "name": clf.name, "rows": out}, indent=1))
    return out


def segmenter_masks_markdown(res: dict) -> str:
    """The section of :func:`segmenter_masks`' rows."""
    from results_md import machine_line

    def cell(c: dict | None) -> str:
        if c is None:
            return "-"
        return f"{c['exact']:.3f} / {c['red_green']:.3f} / {c['green_called_red']} of {c['green']}"

    lines = [machine_line(), "",
             f"`benchmarks/bench_led.py --segmenter-masks {res['model']} [MODEL ...]`: the shipped LR (`{res['name']}`) on the 8 photos of "
             "`tomato-plant-factory-calib` (167 boxes: 75 green, 92 red; **tuning data**, as in the section above), its crops cut as "
             "`p2ag run` cuts them: each labelled box takes the mask of the YOLACT detection whose box overlaps it most (box IoU at "
             "least the row's), cut to the box; the boxes no detection matches keep the inscribed ellipse. The white balance and the "
             "foliage reference are unchanged (from the labelled boxes). Calibrated: nested leave-one-photo-out as above, on the mask "
             "crops; *calibrated on ellipses*: fitted on the boxes' ellipses (what `--calibrate` fits on), scored on the mask crops. "
             "Cells: exact / red/green / green called ripe or half-ripe.", "",
             "| crops | boxes given a mask | no calibration | calibrated | calibrated on ellipses, scored on masks |",
             "|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['crops']} | {r['masks_taken']} of 167 | {cell(r['default'])} | {cell(r['calibrated'])} | "
                     f"{cell(r.get('calibrated_on_ellipses'))} |")
    lines += ["", "Reading (the run of 2026-12-25, written by hand): the masks move one or two crops of 167 either way, within what "
              "another eight photos could change. The shipped segmenter's masks take two green crops off the uncalibrated default's "
              "six called ripe or half-ripe (a box whose rim held a stem or a red neighbour), and calibration on them loses two red "
              "crops; a calibration fitted on the boxes' ellipses and applied to masks, as a grower's `--calibrate` then `p2ag run` "
              "do, scores as well as one fitted on masks, so the two crop shapes need no calibration of their own. Nothing was "
              "changed: `--calibrate` and the scoring of box-only sets keep the ellipses."]
    return "\n".join(lines)


def _timed(fn) -> float:  # noqa: ANN001
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--copies", type=int, default=2, help="narrow-band LED copies of every training photo (cached)")
    ap.add_argument("--white-balances", default="shades_of_grey", help="comma-separated white balances to extract and compare")
    ap.add_argument("--recipes", default="", help="FEATURES:WB:COPIES[:CLIP],... to compare (CLIP: the clip quantile; default: "
                    "every feature set x wb x {0, copies}, no clipping)")
    ap.add_argument("--kinds", default="lr", help="comma-separated model kinds to compare (lr, svm, knn)")
    ap.add_argument("--default", help="FEATURES:WB:COPIES[:CLIP]: the recipe of the default models (chosen on the tuning rows)")
    ap.add_argument("--before", type=Path, help="the LR to compare the default with (default: the shipped ripeness_lr.npz; after "
                    "--ship, the one shipped before: `git show 6382f2c:src/p2ag/models/ripeness_lr.npz > runs/led/ripeness_lr_before.npz`)")
    ap.add_argument("--ship", action="store_true", help="write src/p2ag/models/ripeness_{kind}.npz with --default")
    ap.add_argument("--ship-kinds", default="lr,svm,knn", help="the kinds --ship writes")
    ap.add_argument("--no-results", action="store_true", help="print the section, do not write docs/RESULTS.md")
    ap.add_argument("--section", default=SECTION, help=f"the docs/RESULTS.md section to write (replaced if it exists, else appended at "
                    f"the end; default {SECTION!r})")
    ap.add_argument("--looked-at", type=Path, metavar="FILE", help="a hand-written note (markdown) on the error crops, put under "
                    "their table (it is a look, not a measurement: date it)")
    ap.add_argument("--from-json", type=Path, help="only rewrite the RESULTS.md section from a saved runs/led/bench_led.json")
    ap.add_argument("--also-calibrate", help="FEATURES:WB:COPIES[:CLIP]: one more base recipe to calibrate (nested leave-one-photo-out); "
                    "its scores go to runs/led/also_calibrated.json and into the section")
    ap.add_argument("--speed", nargs="+", type=Path, metavar="MODEL", help="only time RipenessClassifier.predict of these model "
                    "files on 12 Laboro val photos (best of 3)")
    ap.add_argument("--sim", nargs="+", type=Path, metavar="MODEL", help="only score these model files on 6 simulated plants "
                    "(seed 9100, quarter-sphere views, labelled masks)")
    ap.add_argument("--gate-sweep", type=Path, metavar="MODEL", help="only try bounds of the foliage gate of shades_of_grey_leaf "
                    "with this LR on the 8 photos, default and calibrated (runs/led/gate_sweep.json)")
    ap.add_argument("--strength-rules", nargs="+", type=Path, metavar="MODEL", help="only calibrate these LR files on the 8 "
                    "photos (nested leave-one-photo-out) under both strength rules (runs/led/strength_rules.json)")
    ap.add_argument("--calibration-variants", type=Path, metavar="MODEL", help="only calibrate this LR on the 8 photos (nested "
                    "leave-one-photo-out) as shipped, with green crops weighted 2x / 4x, and with the red row started from the mean of "
                    "the ripe and half-ripe rows (runs/led/calibration_variants.json)")
    ap.add_argument("--segmenter-masks", nargs="+", metavar="MODEL", help="only score the shipped LR on the 8 photos with the masks "
                    "of these YOLACT models ('default' = the shipped one) inside the labelled boxes, without and with calibration, and "
                    "write the section 'Ripeness under LED grow light: the segmenter's masks inside the boxes (issue 23)' "
                    "(runs/led/segmenter_masks.json)")
    args = ap.parse_args()
    if args.segmenter_masks:
        from p2ag.classification import RipenessClassifier, shipped_model_path
        from results_md import update_section

        path = shipped_model_path("lr")
        rows = segmenter_masks(path, args.segmenter_masks)
        md = segmenter_masks_markdown({"model": str(path.relative_to(ROOT)), "name": RipenessClassifier.load(path).name, "rows": rows})
        print(md)
        if not args.no_results:
            update_section("Ripeness under LED grow light: the segmenter's masks inside the boxes (issue 23)", md)
        return
    if args.calibration_variants:
        calibration_variants(args.calibration_variants)
        return
    if args.strength_rules:
        strength_rules(args.strength_rules)
        return
    if args.gate_sweep:
        gate_sweep(args.gate_sweep, [(0.0, 0.25), (0.0, 0.5), (0.1, 0.5), (0.2, 0.6), (0.3, 0.8)])
        return
    if args.sim:
        sim_check(args.sim)
        return
    if args.speed:
        speed(args.speed)
        return
    also = CACHE / "also_calibrated.json"
    if args.also_calibrate:
        fs, wb, c, q = parse_recipe(args.also_calibrate)
        base, _ = fit("lr", wb, c, args.copies, fs, q)
        also.write_text(json.dumps({"name": base.name, "recipe": [fs, wb, c, q], "val": val_scores(base, wb, fs),
                                    "calibrated": calibrated(base, wb, fs)}))
        print(also.read_text())
        return
    if args.from_json:
        from results_md import update_section

        res = json.loads(args.from_json.read_text())
        for key in ("speed", "sim_check", "gate_sweep", "strength_rules", "calibration_variants"):
            if (CACHE / f"{key}.json").is_file():
                res[key] = json.loads((CACHE / f"{key}.json").read_text())
        if also.is_file():
            res["also"] = json.loads(also.read_text())
        if args.looked_at:
            res["looked_at"] = args.looked_at.read_text().strip()
        update_section(args.section, markdown(res))
        return
    wbs = args.white_balances.split(",")
    if args.recipes:
        recipes = [parse_recipe(r) for r in args.recipes.split(",")]
    else:
        recipes = [(fs, wb, c, None) for fs in ("colour_texture", "chroma_texture", "colour_chroma_texture") for wb in wbs
                   for c in (0, args.copies)]
    for ex, wb in sorted({(source_set(r[0]), r[1]) for r in recipes} | {(ALL, "shades_of_grey")}):  # fill the cache
        crops("grower", GROWER, wb, extracted=ex)
        for light in ("none", "narrow_band_led", "led_purple"):
            crops("laboro_val", VAL["laboro_val"], wb, light, extracted=ex)
        crops("okng_val", VAL["okng_val"], wb, extracted=ex)
        with_copies = any(source_set(r[0]) == ex and r[1] == wb and r[2] > 0 for r in recipes)
        if not any(source_set(r[0]) == ex and r[1] == wb for r in recipes):
            continue  # (ALL, shades_of_grey) only for the colour table: no training crops needed
        for name, spec in TRAIN.items():
            crops(name, spec, wb, "none", args.copies if with_copies else 0, extracted=ex)
    import os

    res = {"date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
           "load": "load average %.1f at the start" % os.getloadavg()[0], "runs": compare(recipes, args.copies,
                                                                                                       args.kinds.split(","))}
    (CACHE / "bench_led.json").write_text(json.dumps(res, indent=1))
    if not args.default:
        return
    default = parse_recipe(args.default)
    fs, wb, c, q = default
    from p2ag.classification import RipenessClassifier, shipped_model_path

    today_clf = RipenessClassifier.load(args.before or shipped_model_path("lr"))  # the LR shipped before (--ship replaces it)
    if today_clf.kind != "lr" or today_clf.feature_set not in BEFORE_SETS:
        raise SystemExit(f"--before must be an LR of {', '.join(BEFORE_SETS)}, it is {today_clf.name}")
    t_fs, t_wb = today_clf.feature_set, today_clf.white_balance
    new_clf, _ = fit("lr", wb, c, args.copies, fs, q)
    res["today"] = {"name": today_clf.name, "val": val_scores(today_clf, t_wb, t_fs), "bytes": today_clf.path.stat().st_size,
                    "clips": today_clf.clip is not None}
    res["default"] = {"name": new_clf.name, "recipe": list(default), "val": val_scores(new_clf, wb, fs), "bytes": len(new_clf.to_bytes())}
    res["calibrated_today"] = calibrated(today_clf, t_wb, t_fs)
    res["calibrated_default"] = calibrated(new_clf, wb, fs)
    res["diagnosis"] = diagnosis(today_clf, t_wb, t_fs)
    res["diagnosis_default"] = diagnosis(new_clf, wb, fs)
    res["error_crops"] = error_crops(today_clf, t_wb, t_fs, res["calibrated_today"]["pred"])
    if args.looked_at:
        res["looked_at"] = args.looked_at.read_text().strip()
    res["foliage_gate"] = foliage_gate()
    res["colour_table"] = colour_table("shades_of_grey")
    picture()
    if args.ship:
        res["shipped"] = ship(default, args.copies, args.ship_kinds.split(","))
    res["command_s"] = time_command(wb)
    (CACHE / "bench_led.json").write_text(json.dumps(res, indent=1))
    if also.is_file():
        res["also"] = json.loads(also.read_text())
    md = markdown(res)
    print(md)
    if not args.no_results:
        from results_md import update_section

        update_section(args.section, md)


if __name__ == "__main__":
    main()
