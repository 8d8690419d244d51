"""Robustness to the scene's light: ripeness (and segmentation) on the Laboro val split under fixed colour casts.

Every photo of the project's Laboro val split (:func:`p2ag.io.splits.laboro_split`) and of the
OK/NG val split is seen under each fixed illuminant of :data:`p2ag.colour.ILLUMINANTS` (``none``
is the untouched split); ripeness models are trained the way the shipped ones are (Laboro train
split + extra-640 + OK/NG train split + the simulated crops of models/ripeness_MODEL_CARD.md)
and compared:

- (a) the features as they were (no white balance, no augmentation);
- (b) each per-image white balance of :data:`p2ag.colour.WHITE_BALANCES` before the features;
- (c) ``leaf``: colour relative to the leaves' (the median of the mid-bright non-fruit pixels);
- (d) training with illuminant augmentation: every training photo also seen under ``--copies``
  random lights (:func:`p2ag.colour.random_illuminant`), and the combinations with (b) / (c).

Reported per illuminant: ripeness accuracy (four labels), red/green agreement (red = ripe or
half_ripe, green = unripe; a fruit called rotten agrees with neither), OK/NG accuracy and
rotten/sound; with ``--segmentation`` also the shipped segmenter's agnostic mask AP50 per
illuminant (`p2ag eval segmentation --illuminant`).  The choice of method is made on these
val splits (so they are tuning data, not a held-out test).

    python benchmarks/bench_robustness.py [--copies 3] [--segmentation] [--ship grey_world:3] [--no-results]
    python benchmarks/bench_robustness.py --canonical     # the CANONICAL_LIGHT numbers of p2ag.colour

Features are cached per (crop set, light, white balance) in runs/robustness/ (``--refresh``).
Simulated training crops come from runs/sim_cls_train_7000_40 and runs/sim_cls_train_qs_7100_40
(made with ``p2ag simulate`` when missing, as benchmarks/bench_classification.py does).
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
from p2ag.colour import ILLUMINANTS, WHITE_BALANCES, apply_illuminant  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
RUNS = ROOT / "runs"
CACHE = RUNS / "robustness"
FEATURES = "colour_texture"
CACHE_VERSION = "1"


def _src(rel: str, whole: bool = False) -> Source:
    return Source(DATA / rel / "annotations.json", DATA / rel / "images", whole)


def sim_sources() -> list[Source]:
    from bench_classification import simulate

    d1 = simulate(RUNS / "sim_cls_train_7000_40", 40, 7000)
    d2 = simulate(RUNS / "sim_cls_train_qs_7100_40", 40, 7100, "quarter-sphere")
    return [Source(d / "annotations.json", d, True) for d in (d1, d2)]


def train_specs() -> dict[str, tuple[list[Source], str, bool]]:
    """name -> (sources, split, ok_ng) of the training crop sets (as models/ripeness_MODEL_CARD.md)."""
    return {
        "laboro_train": ([_src("laboro-tomato/train")], "train", False),
        "laboro_extra640": ([_src("laboro-tomato/extra-640", True)], "train", False),
        "okng_train": ([_src("tomato-ok-ng/train")], "train", True),
        "sim_train": (sim_sources(), "train", False),
    }


def val_specs() -> dict[str, tuple[list[Source], str, bool]]:
    return {
        "laboro_val": ([_src("laboro-tomato/train")], "val", False),
        "okng_val": ([_src("tomato-ok-ng/train")], "val", True),
    }


def crops(name: str, spec: tuple[list[Source], str, bool], white_balance: str, light: str = "none", copies: int = 0,
          refresh: bool = False) -> CropSet:
    """The crop set ``name`` (features, labels, copy index in ``sources[0]['copy']``), cached."""
    srcs, split, ok_ng = spec
    key = json.dumps([CACHE_VERSION, name, [str(s) for s in srcs], split, ok_ng, white_balance, light, copies])
    path = CACHE / f"{name}__{light}__{white_balance}__c{copies}__{hashlib.sha1(key.encode()).hexdigest()[:8]}.npz"
    if path.is_file() and not refresh:
        z = np.load(path, allow_pickle=False)
        return CropSet({FEATURES: z["X"]}, z["y"], list(z["groups"]), z["from_mask"], 0, [{"copy": z["copy"]}],
                       {FEATURES: float(z["seconds"])}, z["damage"])
    cast = None if light == "none" else (lambda rgb, il=ILLUMINANTS[light]: apply_illuminant(rgb, il))
    t = time.time()
    cs = CropSet.concat([load_crops(s, [FEATURES], split=split, ok_ng=ok_ng, transform=cast, white_balance=white_balance,
                                    illuminant_copies=copies) for s in srcs])
    # copy index: each photo's crops come as copies + 1 runs of equal length
    copy = np.zeros(len(cs), np.int64)
    i = 0
    while i < len(cs):
        j = i
        while j < len(cs) and cs.groups[j] == cs.groups[i]:
            j += 1
        copy[i:j] = np.arange(j - i) // max((j - i) // (copies + 1), 1)
        i = j
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, X=cs.features[FEATURES], y=cs.y, groups=np.array(cs.groups), from_mask=cs.from_mask, copy=copy,
             seconds=np.array(cs.feature_seconds[FEATURES]), damage=cs.damage_only)
    tmp.replace(path)
    print(f"  {name} light={light} wb={white_balance} copies={copies}: {len(cs)} crops ({time.time() - t:.0f} s)", flush=True)
    return CropSet(cs.features, cs.y, cs.groups, cs.from_mask, 0, [{"copy": copy}], cs.feature_seconds, cs.damage_only)


def canonical() -> None:
    """Median light estimate of each white balance over the Laboro train photos (fruit left out)."""
    from p2ag.classification.features import fruit_region
    from p2ag.colour import estimate_light
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.io.splits import laboro_split

    src = _src("laboro-tomato/train")
    ds = CocoDataset.load(src.annotations)
    est: dict[str, list[np.ndarray]] = {m: [] for m in WHITE_BALANCES[1:]}
    for im in ds.images:
        if laboro_split(im.file_name) != "train":
            continue
        rgb = read_rgb(ds.image_path(im, src.images))
        anns = ds.annotations(im.id)
        region = fruit_region(rgb.shape[:2], [ds.mask(a) for a in anns], np.array([a.bbox_xyxy for a in anns]).reshape(-1, 4))
        for m in est:
            e = estimate_light(rgb, m, region)
            if e is not None:
                est[m].append(e)
    for m, v in est.items():
        print(f'    "{m}": {tuple(round(float(x), 4) for x in np.median(np.array(v), axis=0))},  # {len(v)} photos')


def extract(white_balances: list[str], copies: int, refresh: bool = False) -> None:
    """Fill the cache: val sets under every fixed light, train sets with ``copies`` random lights."""
    for wb in white_balances:
        for name, spec in val_specs().items():
            for light in ILLUMINANTS:
                crops(name, spec, wb, light, 0, refresh)
    for wb in white_balances:
        for name, spec in train_specs().items():
            crops(name, spec, wb, "none", copies, refresh)


def training_data(white_balance: str, copies: int, cached_copies: int, refresh: bool = False) -> tuple[np.ndarray, ...]:
    """Features, labels and OK/NG flags of the training sets with their first ``copies`` random lights."""
    Xs, ys, ds = [], [], []
    for name, spec in train_specs().items():
        cs = crops(name, spec, white_balance, "none", cached_copies, refresh)
        keep = cs.sources[0]["copy"] <= copies
        Xs.append(cs.features[FEATURES][keep])
        ys.append(cs.y[keep])
        ds.append(cs.damage_only[keep])
    return np.concatenate(Xs), np.concatenate(ys), np.concatenate(ds)


def red_green(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Share of fruit whose predicted colour class agrees: red = ripe|half_ripe, green = unripe
    (rotten agrees with neither)."""
    red = {LABELS.index("ripe"), LABELS.index("half_ripe")}
    green = LABELS.index("unripe")
    t_red = np.isin(y_true, list(red))
    ok = np.where(t_red, np.isin(y_pred, list(red)), y_pred == green)
    sel = t_red | (y_true == green)
    return round(float(ok[sel].mean()), 4)


def score(clf, white_balance: str, refresh: bool = False) -> dict:  # noqa: ANN001
    """Per val set and light: accuracy (and red/green, rotten/sound), confusion on Laboro."""
    from p2ag.classification.evaluate import metrics

    out: dict = {}
    for name, spec in val_specs().items():
        out[name] = {}
        for light in ILLUMINANTS:
            cs = crops(name, spec, white_balance, light, 0, refresh)
            pred = clf.predict_proba_features(cs.features[FEATURES]).argmax(1)
            m = metrics(cs.y, pred)
            r = {"accuracy": m["accuracy"], "macro_f1": m["macro_f1"]}
            if name == "laboro_val":
                r["red_green"] = red_green(cs.y, pred)
                r["confusion"] = [row[:4] for row in m["confusion"][:3]]
            else:
                r["rotten_vs_sound"] = m["rotten_vs_sound"]["accuracy"]
            out[name][light] = r
    return out


def fit(kind: str, white_balance: str, copies: int, cached_copies: int, refresh: bool = False, **opts):  # noqa: ANN201
    from p2ag.classification.train import fit_classifier

    X, y, damage = training_data(white_balance, copies, cached_copies, refresh)
    meta = {"training": "real+sim", "sources": list(train_specs()), "illuminant_copies": copies,
            "licences": ["Laboro Tomato: CC BY-NC-SA 4.0 (non-commercial)", "tomato-ok-ng: none stated upstream",
                         "p2ag simulated fruit: project's own"],
            "sim_datasets": {"plants": 40, "train_seeds": [7000, 7100], "viewpoints": ["random", "quarter-sphere"]}}
    return fit_classifier(kind, X, y, FEATURES, damage_only=damage, seed=0, meta=meta, white_balance=white_balance, **opts), len(y)


def summary(res: dict) -> dict:
    lv, ov = res["laboro_val"], res["okng_val"]
    casts = [k for k in ILLUMINANTS if k != "none"]
    return {"laboro_none": lv["none"]["accuracy"], "laboro_worst": min(lv[k]["accuracy"] for k in casts),
            "laboro_mean_cast": round(float(np.mean([lv[k]["accuracy"] for k in casts])), 4),
            "rg_none": lv["none"]["red_green"], "rg_worst": min(lv[k]["red_green"] for k in casts),
            "okng_none": ov["none"]["accuracy"], "okng_worst": min(ov[k]["accuracy"] for k in casts)}


def compare(white_balances: list[str], copies: int, kinds: list[str], refresh: bool = False) -> list[dict]:
    runs = []
    for kind in kinds:
        for wb in white_balances:
            for c in sorted({0, copies}):
                t = time.time()
                clf, n = fit(kind, wb, c, copies, refresh)
                res = score(clf, wb, refresh)
                run = {"model": kind, "white_balance": wb, "copies": c, "train_crops": n, "fit_s": round(time.time() - t, 1),
                       "model_bytes": len(clf.to_bytes()), "val": res, "summary": summary(res)}
                runs.append(run)
                s = run["summary"]
                print(f"{kind} wb={wb:15s} copies={c}: laboro {s['laboro_none']:.3f} worst cast {s['laboro_worst']:.3f} "
                      f"mean cast {s['laboro_mean_cast']:.3f} | red/green {s['rg_none']:.3f} worst {s['rg_worst']:.3f} | "
                      f"okng {s['okng_none']:.3f} worst {s['okng_worst']:.3f} ({run['fit_s']} s)", flush=True)
    return runs


if __name__ == "__main__" and sys.argv[1:2] == ["--extract"]:
    extract(sys.argv[2].split(","), int(sys.argv[3]))
    sys.exit(0)
