"""Robustness to the scene's light: ripeness (and segmentation) on the Laboro val split under fixed colour casts.

Every photo of the project's Laboro val split (:func:`p2ag.io.splits.laboro_split`) and of the
OK/NG val split is seen under each fixed illuminant of :data:`p2ag.colour.ILLUMINANTS` (``none``
is the untouched split); ripeness models are trained the way the shipped ones are (Laboro train
split + extra-640 + OK/NG train split, src/p2ag/models/ripeness_MODEL_CARD.md; ``--train-sets`` adds the
simulated crops they were trained with before 2026-12-15)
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
Simulated training crops (``--train-sets ...,sim_train``) come from runs/sim_cls_train_7000_40 and
runs/sim_cls_train_qs_7100_40 (made with ``p2ag simulate`` when missing, as
benchmarks/bench_classification.py does).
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
from p2ag.colour import ESTIMATORS, ILLUMINANTS, WHITE_BALANCES, apply_illuminant  # noqa: E402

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


#: The crop sets the models are trained on (``--train-sets``). Real photos only since 2026-12-15:
#: with the simulated crops added, the LR scored 0.896 on the Laboro val split against 0.914
#: without them, and the simulated robot has a classifier of its own (src/p2ag/models/ripeness_simcam_lr.npz).
TRAIN_SETS = ["laboro_train", "laboro_extra640", "okng_train"]
TRAIN_SET_NAMES = {"laboro_train": "Laboro train split", "laboro_extra640": "extra-640", "okng_train": "OK/NG train split",
                   "sim_train": "4285 simulated crops"}


def train_specs(sets: list[str] | None = None) -> dict[str, tuple[list[Source], str, bool]]:
    """name -> (sources, split, ok_ng) of the crop sets a model can be trained on (``sets``, by
    default the ones in :data:`TRAIN_SETS`; src/p2ag/models/ripeness_MODEL_CARD.md)."""
    specs = {
        "laboro_train": lambda: [_src("laboro-tomato/train")],
        "laboro_extra640": lambda: [_src("laboro-tomato/extra-640", True)],
        "okng_train": lambda: [_src("tomato-ok-ng/train")],
        "sim_train": sim_sources,
    }
    return {name: (specs[name](), "train", name == "okng_train") for name in (TRAIN_SETS if sets is None else sets)}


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
    copy = copy_index(cs.groups, copies)
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, X=cs.features[FEATURES], y=cs.y, groups=np.array(cs.groups), from_mask=cs.from_mask, copy=copy,
             seconds=np.array(cs.feature_seconds[FEATURES]), damage=cs.damage_only)
    tmp.replace(path)
    print(f"  {name} light={light} wb={white_balance} copies={copies}: {len(cs)} crops ({time.time() - t:.0f} s)", flush=True)
    return CropSet(cs.features, cs.y, cs.groups, cs.from_mask, 0, [{"copy": copy}], cs.feature_seconds, cs.damage_only)


def copy_index(groups: list[str], copies: int) -> np.ndarray:
    """Which copy of its photo each crop is (0 = as it is): each photo's crops come as copies + 1
    runs of equal length."""
    copy = np.zeros(len(groups), np.int64)
    i = 0
    while i < len(groups):
        j = i
        while j < len(groups) and groups[j] == groups[i]:
            j += 1
        copy[i:j] = np.arange(j - i) // max((j - i) // (copies + 1), 1)
        i = j
    return copy


def canonical() -> None:
    """Median light estimate of each white balance over the Laboro train photos (fruit left out)."""
    from p2ag.classification.features import fruit_region
    from p2ag.colour import estimate_light
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb
    from p2ag.io.splits import laboro_split

    src = _src("laboro-tomato/train")
    ds = CocoDataset.load(src.annotations)
    est: dict[str, list[np.ndarray]] = {m: [] for m in ESTIMATORS}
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
    """Fill the cache: val sets under every fixed light, train sets with ``copies`` random lights
    (one white balance after another)."""
    for wb in white_balances:
        for name, spec in val_specs().items():
            for light in ILLUMINANTS:
                crops(name, spec, wb, light, 0, refresh)
        for name, spec in train_specs().items():
            crops(name, spec, wb, "none", copies, refresh)


def training_data(white_balance: str, copies: int, cached_copies: int, refresh: bool = False,
                  sets: list[str] | None = None) -> tuple[np.ndarray, ...]:
    """Features, labels and OK/NG flags of the training sets (``sets``, default :data:`TRAIN_SETS`)
    with their first ``copies`` random lights."""
    Xs, ys, ds = [], [], []
    for name, spec in train_specs(sets).items():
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
    meta = {"training": "real+sim" if "sim_train" in TRAIN_SETS else "real", "sources": list(train_specs()), "illuminant_copies": copies,
            "licences": ["Laboro Tomato: CC BY-NC-SA 4.0 (non-commercial)", "tomato-ok-ng: none stated upstream"]}
    if "sim_train" in TRAIN_SETS:
        meta["licences"].append("p2ag simulated fruit: project's own")
        meta["sim_datasets"] = {"plants": 40, "train_seeds": [7000, 7100], "viewpoints": ["random", "quarter-sphere"]}
    return fit_classifier(kind, X, y, FEATURES, damage_only=damage, seed=0, meta=meta, white_balance=white_balance, **opts), len(y)


def summary(res: dict) -> dict:
    lv, ov = res["laboro_val"], res["okng_val"]
    casts = [k for k in ILLUMINANTS if k != "none"]
    return {"laboro_none": lv["none"]["accuracy"], "laboro_worst": min(lv[k]["accuracy"] for k in casts),
            "laboro_mean_cast": round(float(np.mean([lv[k]["accuracy"] for k in casts])), 4),
            "rg_none": lv["none"]["red_green"], "rg_worst": min(lv[k]["red_green"] for k in casts),
            "okng_none": ov["none"]["accuracy"], "okng_worst": min(ov[k]["accuracy"] for k in casts)}


def compare(pairs: list[tuple[str, int]], copies: int, kinds: list[str], refresh: bool = False) -> list[dict]:
    """LR (or ``kinds``) trained with each (white balance, random-light copies) pair, scored per light."""
    runs = []
    for kind in kinds:
        for wb, c in pairs:
            saved = CACHE / f"run__{kind}__{wb}__c{c}__of{copies}__{'+'.join(TRAIN_SETS)}__v{CACHE_VERSION}.json"
            if saved.is_file() and not refresh:  # the scores of a fit made before on the same cached features
                run = json.loads(saved.read_text())
            else:
                t = time.time()
                clf, n = fit(kind, wb, c, copies, refresh)
                res = score(clf, wb, refresh)
                run = {"model": kind, "white_balance": wb, "copies": c, "train_crops": n, "fit_s": round(time.time() - t, 1),
                       "model_bytes": len(clf.to_bytes()), "val": res, "summary": summary(res)}
                saved.write_text(json.dumps(run))
            runs.append(run)
            s = run["summary"]
            print(f"{kind} wb={wb:15s} copies={c}: laboro {s['laboro_none']:.3f} worst cast {s['laboro_worst']:.3f} "
                  f"mean cast {s['laboro_mean_cast']:.3f} | red/green {s['rg_none']:.3f} worst {s['rg_worst']:.3f} | "
                  f"okng {s['okng_none']:.3f} worst {s['okng_worst']:.3f} ({run.get('fit_s', '?')} s)", flush=True)
    return runs


def segmentation(threads: int = 2) -> dict:
    """Agnostic mask AP50 (and the shipped classifier's ripeness AP50) of the shipped segmenter on
    the Laboro val split under each light."""
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    src = _src("laboro-tomato/train")
    out = {}
    for light in ILLUMINANTS:
        rep = evaluate_segmentation(src.images, src.annotations, RUNS / f"robustness_seg_{light}.json", split="val",
                                    threads=threads, progress=False, illuminant=light)
        out[light] = {"mask_ap50": rep["agnostic"]["mask_ap50"], "mask_ap": rep["agnostic"]["mask_ap"],
                      "ripeness_mask_ap50": (rep["ripeness"] or {}).get("mask_ap50"), "segmenter": rep["segmenter"],
                      "classifier": rep["classifier"]}
        print(f"segmentation {light}: mask AP50 {out[light]['mask_ap50']}", flush=True)
    return out


def ship(kinds: list[str], white_balance: str, copies: int, cached_copies: int, refresh: bool = False) -> list[dict]:
    """Train the shipped models with the chosen recipe and write src/p2ag/models/ripeness_{kind}.npz."""
    from p2ag.classification.evaluate import time_model

    part = CACHE / "part_shipped.json"
    shipped = [r for r in (json.loads(part.read_text()) if part.is_file() and not refresh else []) if r["model"] not in kinds]
    for kind in kinds:
        # SVM: without the random-light copies (a 50k-crop RBF SVM with Platt scaling is too slow to fit here)
        kind_copies = 0 if kind == "svm" else copies
        clf, n = fit(kind, white_balance, kind_copies, cached_copies, refresh)
        res = score(clf, white_balance, refresh)
        clf.meta["validation"] = {"laboro_val": res["laboro_val"]["none"]["accuracy"], "okng_val": res["okng_val"]["none"]["accuracy"],
                                  "laboro_val_per_illuminant": {k: v["accuracy"] for k, v in res["laboro_val"].items()},
                                  "note": "the white balance and augmentation were chosen on these val splits"}
        path = ROOT / "src" / "p2ag" / "models" / f"ripeness_{kind}.npz"
        nbytes = clf.save(path)
        cs = crops("laboro_val", val_specs()["laboro_val"], white_balance, "none", 0, refresh)
        us = 1e6 * (cs.feature_seconds[FEATURES] / len(cs) + time_model(clf, cs.features[FEATURES]))
        shipped.append({"model": kind, "bytes": nbytes, "us_per_crop": round(us, 1), "train_crops": n, "val": res,
                        "summary": summary(res), "white_balance": white_balance, "copies": kind_copies})
        part.write_text(json.dumps(shipped))  # after each model (and with earlier runs' other models): a cut-short run keeps what it made
        print(f"shipped {path} ({nbytes} bytes, {us:.0f} us/crop): {summary(res)}", flush=True)
    return shipped


def calibration(white_balance: str, copies: int, cached_copies: int, sizes: tuple[int, ...] = (24, 48),
                draws: int = 5, strengths: tuple[float, ...] = (0.3, 1.0, 3.0), refresh: bool = False) -> dict:
    """The calibration recipe (`p2ag train classifier --calibrate`): a few labelled crops of a new
    camera or light adapt the LR model.  Crops are drawn class-balanced from photos outside the
    evaluation set, ``draws`` times, and the mean (min) accuracy reported:

    - LED: the model trained as shipped; crops of Laboro *train*-split photos under ``led_purple``
      / ``led_pink``; scored on the Laboro val split under the same light;
    - OK/NG as a new camera: the model trained without any OK/NG photo (the other training sets and
      the simulated crops, which hold the only other rotten fruit);
      crops of OK/NG *train*-split photos; scored on the OK/NG val split.
    """
    from p2ag.classification.evaluate import metrics
    from p2ag.classification.train import calibrate as fit_calibration, fit_classifier

    def draw(cs: CropSet, n: int, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        classes = np.unique(cs.y)
        per = [np.flatnonzero(cs.y == c) for c in classes]
        take = [rng.choice(ix, min(len(ix), n // len(classes)), replace=False) for ix in per]
        return np.concatenate(take)

    out: dict = {}
    base, _ = fit("lr", white_balance, copies, cached_copies, refresh)
    cases = []
    for light in ("led_purple", "led_pink"):
        cal_set = crops("laboro_train", train_specs()["laboro_train"], white_balance, light, 0, refresh)
        val = crops("laboro_val", val_specs()["laboro_val"], white_balance, light, 0, refresh)
        cases.append((f"laboro_val_{light}", base, cal_set, val))
    # without OK/NG the real photos hold no rotten fruit: the simulated crops give the model that class
    # (calibration adapts a model's classes, it does not add any)
    no_okng_sets = [t for t in TRAIN_SETS if t != "okng_train"] + (["sim_train"] if "sim_train" not in TRAIN_SETS else [])
    X, y, damage = training_data(white_balance, copies, cached_copies, refresh, sets=no_okng_sets)
    no_okng = fit_classifier("lr", X, y, FEATURES, damage_only=damage, seed=0, white_balance=white_balance,
                             meta={"training": "+".join(no_okng_sets) + ", no OK/NG"})
    okng = crops("okng_train", train_specs()["okng_train"], white_balance, "none", cached_copies, refresh)
    first = okng.sources[0]["copy"] == 0
    okng_train = CropSet({FEATURES: okng.features[FEATURES][first]}, okng.y[first])
    okng_val = crops("okng_val", val_specs()["okng_val"], white_balance, "none", 0, refresh)
    cases.append(("okng_val_new_camera", no_okng, okng_train, okng_val))
    for name, model, cal_set, val in cases:
        acc0 = metrics(val.y, model.predict_proba_features(val.features[FEATURES]).argmax(1))["accuracy"]
        row: dict = {"before": acc0}
        for n in sizes:
            for st in strengths:
                accs = []
                for d in range(draws):
                    idx = draw(cal_set, n, d)
                    cal = fit_calibration(model, cal_set.features[FEATURES][idx], cal_set.y[idx], strength=st)
                    accs.append(metrics(val.y, cal.predict_proba_features(val.features[FEATURES]).argmax(1))["accuracy"])
                row[f"{n}@{st}"] = {"mean": round(float(np.mean(accs)), 4), "min": round(float(np.min(accs)), 4)}
        out[name] = row
        print(f"calibration {name}: {row}", flush=True)
    return out


def previous(folder: Path) -> dict:
    """The per-light scores of earlier models (FOLDER/ripeness_{lr,knn,svm}.npz, e.g. the models shipped
    before this benchmark: ``git show e7a9d24:models/ripeness_lr.npz``)."""
    from p2ag.classification import RipenessClassifier

    out = {}
    for kind in ("lr", "knn", "svm"):
        path = folder / f"ripeness_{kind}.npz"
        if path.is_file():
            clf = RipenessClassifier.load(path)
            res = score(clf, clf.white_balance)
            out[kind] = {"name": clf.name, "val": res, "summary": summary(res), "white_balance": clf.white_balance or "none"}
    return out


def _previous_rows(res: dict) -> list[tuple[str, str, dict]]:
    """(label, kind, scores) of the earlier models scored by ``--previous`` (one folder or several)."""
    prev = res.get("previous", {})
    if prev and all(isinstance(v, dict) and "val" in v for v in prev.values()):  # one folder (the older layout)
        prev = {"previous shipped": prev}
    return [(label, kind, r) for label, models in prev.items() for kind, r in models.items()]


def markdown(res: dict) -> str:
    casts = list(ILLUMINANTS)
    lines = [
        "## Robustness to the light (colour casts)",
        "",
        f"Measured by `benchmarks/bench_robustness.py` on {res['machine']}, {res['date_utc']} UTC.",
        "Every photo of the Laboro val split (`laboro_split`, 405 crops from the ground-truth masks) and of the OK/NG val",
        "split (`okng_split`, 1001 crops from boxes; OK -> ripe, NG -> rotten) is seen under each fixed light of",
        "`p2ag.colour.ILLUMINANTS` (von Kries gains in linear RGB; `none` is the untouched photo). LR models, trained",
        "like the shipped ones (" + " + ".join(TRAIN_SET_NAMES.get(t, t) for t in res.get("train_sets", [])) + "), with a",
        "per-image white balance before the features (the light estimated outside the fruit: `p2ag.colour`) and/or",
        f"{res['copies']} extra copies of every training photo under random lights (`random_illuminant`). The method",
        "was chosen on these val splits: they are tuning data here; the held-out test sets judge.",
        "Red/green: red = ripe or half_ripe, green = unripe (a fruit called rotten agrees with neither).",
        "us/crop below: features (incl. the white balance's share) + model during extraction, on the shared machine",
        "(other jobs running: pessimistic); see src/p2ag/models/ripeness_MODEL_CARD.md for a quieter measurement.",
        "The simulated crops (4285, `--train-sets ...,sim_train`) were part of the training before 2026-12-15; without them",
        "every real-photo score of the LR went up (the rows *shipped with simulated crops*), and the simulated robot has its own",
        "camera-calibrated classifier (src/p2ag/models/ripeness_simcam_lr.npz).",
        "",
        "Laboro val ripeness accuracy per light:",
        "",
        "| white balance | random-light copies | " + " | ".join(casts) + " | worst cast - none | OK/NG none | OK/NG worst |",
        "|---|---|" + "---|" * (len(casts) + 3),
    ]
    for r in res["runs"]:
        lv, s = r["val"]["laboro_val"], r["summary"]
        lines.append(f"| {r['white_balance']} | {r['copies']} | " + " | ".join(f"{lv[k]['accuracy']:.3f}" for k in casts)
                     + f" | {s['laboro_worst'] - s['laboro_none']:+.3f} | {s['okng_none']:.3f} | {s['okng_worst']:.3f} |")
    for label, kind, r in _previous_rows(res):
        lv, s = r["val"]["laboro_val"], r["summary"]
        lines.append(f"| {label} {kind} ({r.get('white_balance', 'none')}) | 0 | " + " | ".join(f"{lv[k]['accuracy']:.3f}" for k in casts)
                     + f" | {s['laboro_worst'] - s['laboro_none']:+.3f} | {s['okng_none']:.3f} | {s['okng_worst']:.3f} |")
    lines += ["", "Laboro val red/green agreement per light:", "",
              "| white balance | random-light copies | " + " | ".join(casts) + " |", "|---|---|" + "---|" * len(casts)]
    for r in res["runs"]:
        lv = r["val"]["laboro_val"]
        lines.append(f"| {r['white_balance']} | {r['copies']} | " + " | ".join(f"{lv[k]['red_green']:.3f}" for k in casts) + " |")
    lines.append("")
    for sh in res.get("shipped", []):
        lv, ov = sh["val"]["laboro_val"], sh["val"]["okng_val"]
        lines.append(f"Shipped `ripeness_{sh['model']}.npz` (white balance {sh['white_balance']}, {sh['copies']} random-light copies; "
                     f"{sh['bytes']} bytes, {sh['us_per_crop']:.0f} us/crop features + model): "
                     "Laboro val accuracy " + ", ".join(f"{k} {lv[k]['accuracy']:.3f}" for k in casts)
                     + "; red/green " + ", ".join(f"{k} {lv[k]['red_green']:.3f}" for k in casts)
                     + "; OK/NG " + ", ".join(f"{k} {ov[k]['accuracy']:.3f}" for k in casts) + ".")
        lines.append("")
    if res.get("calibration"):
        cal = res["calibration"]
        keys = [k for k in next(iter(cal.values())) if k != "before"]
        lines += ["Calibration (`p2ag train classifier --calibrate`, LR; N class-balanced crops @ strength; mean (min) of 5 draws;"
                  " crops from photos outside the scored split):", "",
                  "| scored on | before | " + " | ".join(keys) + " |", "|---|---|" + "---|" * len(keys)]
        for name, row in cal.items():
            lines.append(f"| {name} | {row['before']:.3f} | " + " | ".join(f"{row[k]['mean']:.3f} ({row[k]['min']:.3f})" for k in keys) + " |")
        lines.append("")
    if res.get("segmentation"):
        seg = res["segmentation"]
        first = next(iter(seg.values()))
        lines += [f"Segmentation on the same photos (`p2ag eval segmentation --split val --illuminant NAME`, the shipped "
                  f"{first['segmenter']}; ripeness AP with {first['classifier']}):", "",
                  "| | " + " | ".join(casts) + " |", "|---|" + "---|" * len(casts),
                  "| agnostic mask AP50 | " + " | ".join(f"{seg[k]['mask_ap50']:.3f}" for k in casts) + " |",
                  "| ripeness mask AP50 | " + " | ".join(
                      f"{seg[k]['ripeness_mask_ap50']:.3f}" if seg[k]["ripeness_mask_ap50"] is not None else "-" for k in casts) + " |", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--copies", type=int, default=3, help="random-light copies of every training photo (the augmented runs)")
    ap.add_argument("--runs", default="none:0,none:3,grey_world:0,grey_world:3,leaf:0,leaf:3,shades_of_grey:0,white_patch:0",
                    help="comma-separated WHITE_BALANCE:COPIES pairs to compare (COPIES 0 or --copies)")
    ap.add_argument("--kinds", default="lr", help="comma-separated model kinds to compare (lr, svm, knn)")
    ap.add_argument("--recipe", help="WHITE_BALANCE:COPIES: the chosen recipe, for --ship and --calibration")
    ap.add_argument("--ship", action="store_true", help="write src/p2ag/models/ripeness_{lr,svm,knn}.npz trained by --recipe")
    ap.add_argument("--calibration", action="store_true", help="measure the calibration recipe on top of --recipe")
    ap.add_argument("--no-compare", action="store_true", help="skip the comparison runs")
    ap.add_argument("--previous", type=Path, nargs="+", help="also score the models ripeness_{lr,knn,svm}.npz in these folders "
                    "(e.g. earlier shipped ones); each folder's name, underscores as spaces, labels its rows")
    ap.add_argument("--ship-kinds", default="lr,svm,knn", help="which models --ship writes")
    ap.add_argument("--segmentation", action="store_true", help="also the shipped segmenter's mask AP50 per light")
    ap.add_argument("--no-results", action="store_true", help="do not touch docs/RESULTS.md")
    ap.add_argument("--refresh", action="store_true", help="recompute the cached features")
    ap.add_argument("--canonical", action="store_true", help="print the CANONICAL_LIGHT estimates and stop")
    ap.add_argument("--train-sets", default=",".join(TRAIN_SETS),
                    help="comma-separated crop sets to train on: laboro_train, laboro_extra640, okng_train, sim_train")
    args = ap.parse_args()
    TRAIN_SETS[:] = [t for t in args.train_sets.split(",") if t]
    CACHE.mkdir(parents=True, exist_ok=True)
    if args.canonical:
        canonical()
        return
    from results_md import machine_description, update_section

    pairs = [(p.split(":")[0], int(p.split(":")[1])) for p in args.runs.split(",") if p]
    res: dict = {"machine": machine_description(), "date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
                 "train_sets": list(TRAIN_SETS),
                 "copies": args.copies, "runs": [] if args.no_compare else compare(pairs, args.copies, args.kinds.split(","), args.refresh)}
    if (args.ship or args.calibration) and not args.recipe:
        ap.error("--ship and --calibration need --recipe WHITE_BALANCE:COPIES")
    if args.recipe:
        wb, copies = args.recipe.split(":")
        res["recipe"] = {"white_balance": wb, "copies": int(copies)}
    # each part is kept in runs/robustness/part_*.json, so that a later run can report it without redoing it
    parts = {"shipped": (args.ship, lambda: ship(args.ship_kinds.split(","), wb, int(copies), args.copies, args.refresh)),
             "calibration": (args.calibration, lambda: calibration(wb, int(copies), args.copies, refresh=args.refresh)),
             "segmentation": (args.segmentation, segmentation),
             "previous": (args.previous is not None,
                          lambda: {f.name.replace("_", " "): previous(f) for f in args.previous})}
    for name, (wanted, make) in parts.items():
        path = CACHE / f"part_{name}.json"
        if wanted:
            res[name] = make()
            path.write_text(json.dumps(res[name]))  # (ship also merges with the models an earlier run shipped)
        elif path.is_file():
            res[name] = json.loads(path.read_text())
    RUNS.mkdir(exist_ok=True)
    (RUNS / "bench_robustness.json").write_text(json.dumps(res, indent=1) + "\n")
    md = markdown(res)
    print(md)
    if not args.no_results:
        update_section("Robustness to the light (colour casts)", md.split("\n", 2)[2])


if __name__ == "__main__" and sys.argv[1:2] == ["--extract"]:
    extract(sys.argv[2].split(","), int(sys.argv[3]))
    sys.exit(0)


if __name__ == "__main__":
    main()
