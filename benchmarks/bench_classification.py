"""Ripeness classification benchmark: LR vs SVM vs kNN, raw downsized crops vs colour statistics.

Trains every (model, feature set) pair on the train side of the project's splits and measures
it on the held-out side:

- real: Laboro ``train`` photos by :func:`p2ag.io.splits.laboro_split` (ripe / half_ripe /
  unripe, crops from the polygon masks) plus all of Laboro ``extra-640`` (train only), and
  tomato-ok-ng photos by :func:`p2ag.io.splits.okng_split` (OK -> ripe, NG -> rotten, crops
  from boxes);
- simulated: datasets written by ``p2ag simulate`` with different seeds (different plants), for
  training and for validation (all four classes); each side has random viewpoints (for variety)
  and the quarter-sphere views the harvest loop takes (the fruit as the robot sees them).

It reports accuracy, macro-F1, the rotten-vs-sound accuracy on OK/NG, microseconds per crop
(features + model, this machine) and model bytes, writes ``out/bench_classification.json``,
replaces the "## Ripeness classification" section of docs/RESULTS.md.  (The shipped models, which
white-balance each image first, are written by ``benchmarks/bench_robustness.py --ship``; the rows
here are without a white balance.)

    python benchmarks/bench_classification.py [--sim-plants 24] [--no-results]

Features are cached in out/bench_classification_features.npz (``--refresh`` to recompute).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from p2ag import LABELS  # noqa: E402
from p2ag.classification.data import CropSet, Source, load_crops  # noqa: E402
from p2ag.classification.evaluate import metrics, time_model  # noqa: E402
from p2ag.classification.train import fit_classifier  # noqa: E402
from results_md import machine_description  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
OUT = ROOT / "out"
FEATURE_SETS = ("colour_texture", "colour", "raw16")
KINDS = ("lr", "svm", "knn")
SIM_TRAIN_SEED, SIM_VAL_SEED = 7000, 9000
QS_SEED_OFFSET = 100  # quarter-sphere datasets take seed + 100 (other plants than the random-view ones)


def _src(rel: str) -> list[Source]:
    """One shared dataset as a crop set's list of sources (simulated crop sets have two)."""
    return [Source(DATA / rel / "annotations.json", DATA / rel / "images")]


def simulate(out: Path, plants: int, seed: int, viewpoints: str = "random") -> Path:
    """A simulated dataset (written once, reused)."""
    if (out / "annotations.json").is_file():
        return out
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cmd = [sys.executable, "-m", "p2ag.cli", "simulate", "--out", str(out), "--plants", str(plants), "--seed", str(seed),
           "--viewpoints", viewpoints, "--overwrite"]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=env)
    return out


def gather(sim_plants: int, refresh: bool) -> dict[str, CropSet]:
    cache = OUT / "bench_classification_features.npz"

    def sim(kind: str, seed: int, plants: int) -> list[Source]:
        qs = seed + QS_SEED_OFFSET
        d1 = simulate(OUT / f"sim_cls_{kind}_{seed}_{plants}", plants, seed)
        d2 = simulate(OUT / f"sim_cls_{kind}_qs_{qs}_{plants}", plants, qs, "quarter-sphere")
        return [Source(d / "annotations.json", d) for d in (d1, d2)]

    n_val = max(sim_plants // 3, 2)
    specs = {
        "laboro_train": (_src("laboro-tomato/train"), "train", False),
        "laboro_extra640": (_src("laboro-tomato/extra-640"), "all", False),
        "okng_train": (_src("tomato-ok-ng/train"), "train", True),
        "sim_train": (sim("train", SIM_TRAIN_SEED, sim_plants), "all", False),
        "laboro_val": (_src("laboro-tomato/train"), "val", False),
        "okng_val": (_src("tomato-ok-ng/train"), "val", True),
        "sim_val": (sim("val", SIM_VAL_SEED, n_val), "all", False),
    }
    key = json.dumps({k: [str(v[0]), v[1]] for k, v in specs.items()}, sort_keys=True)
    if cache.is_file() and not refresh:
        z = np.load(cache, allow_pickle=False)
        if str(z["key"]) == key:
            out = {}
            for name in specs:
                out[name] = CropSet({fs: z[f"{name}__{fs}"] for fs in FEATURE_SETS}, z[f"{name}__y"],
                                    from_mask=z[f"{name}__mask"],
                                    feature_seconds={fs: float(z[f"{name}__t_{fs}"]) for fs in FEATURE_SETS})
            print(f"features from cache {cache}", flush=True)
            return out
    out = {}
    arrays: dict[str, np.ndarray] = {"key": np.array(key)}
    for name, (src, split, ok_ng) in specs.items():
        t = time.time()
        cs = CropSet.concat([load_crops(one, FEATURE_SETS, split=split, ok_ng=ok_ng) for one in src])
        out[name] = cs
        print(f"{name}: {len(cs)} crops {cs.counts()} ({time.time() - t:.1f} s)", flush=True)
        for fs in FEATURE_SETS:
            arrays[f"{name}__{fs}"] = cs.features[fs]
            arrays[f"{name}__t_{fs}"] = np.array(cs.feature_seconds[fs])
        arrays[f"{name}__y"] = cs.y
        arrays[f"{name}__mask"] = cs.from_mask
    OUT.mkdir(exist_ok=True)
    np.savez(cache, **arrays)
    return out


def concat(crops: dict[str, CropSet], names: list[str], fs: str) -> tuple[np.ndarray, ...]:
    """Features, labels, damage-only flags (OK/NG) and source ids of the named crop sets."""
    sets = [crops[n] for n in names]
    X = np.concatenate([s.features[fs] for s in sets])
    y = np.concatenate([s.y for s in sets])
    damage = np.concatenate([np.full(len(s), n.startswith("okng"), bool) for n, s in zip(names, sets)])
    # Laboro train and extra-640 are one source (the same greenhouse, the same labels)
    src_of = {n: ("laboro" if n.startswith("laboro") else n) for n in names}
    ids = {v: i for i, v in enumerate(sorted(set(src_of.values())))}
    groups = np.concatenate([np.full(len(s), ids[src_of[n]], np.int64) for n, s in zip(names, sets)])
    return X, y, damage, groups


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-plants", type=int, default=16, help="simulated training plants (validation: a third as many)")
    ap.add_argument("--ship", action="store_true", help="(moved: benchmarks/bench_robustness.py --ship writes the shipped models)")
    ap.add_argument("--ship-features", default="colour_texture", help="feature set of the shipped models")
    ap.add_argument("--no-results", action="store_true", help="do not touch docs/RESULTS.md")
    ap.add_argument("--refresh", action="store_true", help="recompute the cached features")
    ap.add_argument("--from-json", type=Path, help="only rewrite the RESULTS.md section from a saved out/bench_classification.json")
    args = ap.parse_args()
    if args.ship:  # the shipped models white-balance each image now; this benchmark's features do not
        ap.error("the shipped models are made by benchmarks/bench_robustness.py --recipe shades_of_grey:0 --ship "
                 "(they white-balance each image; see src/p2ag/models/ripeness_MODEL_CARD.md)")
    if args.from_json:
        write_results(markdown(json.loads(args.from_json.read_text())))
        return

    crops = gather(args.sim_plants, args.refresh)
    train_names = ["laboro_train", "laboro_extra640", "okng_train", "sim_train"]
    real_names = ["laboro_train", "laboro_extra640", "okng_train"]
    val_names = ["laboro_val", "okng_val", "sim_val"]
    results: dict = {"machine": machine_description(),
                     "date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
                     "crops": {k: {"n": len(v), "counts": v.counts()} for k, v in crops.items()},
                     "sim_plants": args.sim_plants, "sim_val_plants": max(args.sim_plants // 3, 2),
                     "runs": []}
    plan = [("real+sim", train_names, fs, kind, False) for fs in FEATURE_SETS for kind in KINDS]
    plan += [("real+sim, 2-stage", train_names, "colour_texture", "lr", True)]  # rotten gate + ripeness model
    plan += [("real", real_names, fs, "lr", False) for fs in FEATURE_SETS]  # without simulated fruit
    for training, names, fs, kind, two_stage in plan:
        X, y, damage, groups = concat(crops, names, fs)
        t = time.time()
        meta = {"training": training, "sources": names,
                "licences": ["Laboro Tomato: CC BY-NC-SA 4.0 (non-commercial)",
                             "tomato-ok-ng: none stated upstream", "p2ag simulated fruit: project's own"]}
        clf = fit_classifier(kind, X, y, fs, damage_only=damage, two_stage=two_stage, seed=0, meta=meta)
        fit_s = time.time() - t
        run = {"training": training, "model": kind, "features": fs, "name": clf.name, "train_crops": int(len(y)),
               "fit_s": round(fit_s, 1), "model_bytes": len(clf.to_bytes()), "val": {}}
        for vn in val_names:
            cs = crops[vn]
            Xv = cs.features[fs]
            pred = clf.predict_proba_features(Xv).argmax(1)
            m = metrics(cs.y, pred)
            feat_us = 1e6 * cs.feature_seconds[fs] / max(len(cs), 1)
            m["us_per_crop"] = round(feat_us + 1e6 * time_model(clf, Xv), 1)
            m["us_per_crop_model"] = round(1e6 * time_model(clf, Xv), 1)
            run["val"][vn] = m
        results["runs"].append(run)
        v = run["val"]
        print(f"{training:15s} {clf.name:26s} laboro {v['laboro_val']['accuracy']:.4f} "
              f"okng {v['okng_val']['accuracy']:.4f} (rot/sound {v['okng_val'].get('rotten_vs_sound', {}).get('accuracy')}) "
              f"sim {v['sim_val']['accuracy']:.4f} {run['model_bytes']} B fit {fit_s:.0f} s", flush=True)
        if args.ship and training == "real+sim" and fs == args.ship_features:
            path = ROOT / "src" / "p2ag" / "models" / f"ripeness_{kind}.npz"
            clf.meta["validation"] = {vn: {"accuracy": v[vn]["accuracy"], "macro_f1": v[vn]["macro_f1"]} for vn in val_names}
            clf.meta["sim_datasets"] = {"train_seeds": [SIM_TRAIN_SEED, SIM_TRAIN_SEED + QS_SEED_OFFSET],
                                        "val_seeds": [SIM_VAL_SEED, SIM_VAL_SEED + QS_SEED_OFFSET],
                                        "viewpoints": ["random", "quarter-sphere"], "plants": args.sim_plants}
            n = clf.save(path)
            print(f"  shipped {path} ({n} bytes)", flush=True)
        OUT.mkdir(exist_ok=True)  # after every run, so that a long run leaves its numbers so far
        (OUT / "bench_classification.json").write_text(json.dumps(results, indent=1) + "\n")
    results["load_avg_1min"] = os.getloadavg()[0]
    (OUT / "bench_classification.json").write_text(json.dumps(results, indent=1) + "\n")
    print(markdown(results))
    if not args.no_results:
        write_results(markdown(results))


def markdown(res: dict) -> str:
    c = res["crops"]

    def cnt(name: str) -> str:
        return f"{c[name]['n']} ({', '.join(f'{k} {v}' for k, v in c[name]['counts'].items())})"

    lines = [
        "## Ripeness classification",
        "",
        f"Measured by `benchmarks/bench_classification.py` on {res['machine']}, {res['date_utc']} UTC.",
        "Crops from the ground-truth masks (Laboro, simulated) or boxes (tomato-ok-ng); every model is trained",
        "on the train side of the project's splits and measured on the held-out side:",
        "",
        f"- Laboro val (`laboro_split`, 1024 px photos): {cnt('laboro_val')}",
        f"- OK/NG val (`okng_split`, OK -> ripe, NG -> rotten): {cnt('okng_val')}",
        f"- simulated val (`p2ag simulate`, {res.get('sim_val_plants', '?')} plants with random viewpoints, seed {SIM_VAL_SEED}, "
        f"and as many with quarter-sphere views, seed {SIM_VAL_SEED + QS_SEED_OFFSET}; other plants than the training "
        f"sets' seeds {SIM_TRAIN_SEED} and {SIM_TRAIN_SEED + QS_SEED_OFFSET}, {res.get('sim_plants', '?')} plants each): {cnt('sim_val')}",
        f"- training: Laboro train {c['laboro_train']['n']} + extra-640 {c['laboro_extra640']['n']} + OK/NG train "
        f"{c['okng_train']['n']} + simulated {c['sim_train']['n']} crops",
        "",
        "Accuracy over the four labels, macro-F1 over the labels present in each validation set; rotten/sound: NG told",
        "from OK, any other label counting as sound.",
        "us/crop: features + model per crop (after warm-up of OpenCV's tables), batch of the validation crops, one",
        "process on a shared 2-core machine that was busy with other jobs (a YOLACT training among them): pessimistic."
        + (f" 1-minute load average at the end: {res['load_avg_1min']:.1f}." if "load_avg_1min" in res else ""),
        "",
        "| training | model | features | Laboro acc | Laboro F1 | OK/NG acc | rotten/sound | sim acc | sim F1 | us/crop | bytes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["runs"]:
        lv, ov, sv = r["val"]["laboro_val"], r["val"]["okng_val"], r["val"]["sim_val"]
        us = np.mean([lv["us_per_crop"], ov["us_per_crop"], sv["us_per_crop"]])
        lines.append(
            f"| {r['training']} | {r['name']} | {r['features']} | {lv['accuracy']:.3f} | {lv['macro_f1']:.3f} | "
            f"{ov['accuracy']:.3f} | {ov.get('rotten_vs_sound', {}).get('accuracy', float('nan')):.3f} | "
            f"{sv['accuracy']:.3f} | {sv['macro_f1']:.3f} | {us:.0f} | {r['model_bytes']} |"
        )
    lines.append("")
    flat = [r for r in res["runs"] if r["training"] == "real+sim"]
    if flat:
        def best(key: str, vn: str) -> str:
            r = max(flat, key=lambda r: r["val"][vn][key] if key != "rotten_vs_sound" else r["val"][vn].get(key, {}).get("accuracy", 0))
            v = r["val"][vn][key] if key != "rotten_vs_sound" else r["val"][vn][key]["accuracy"]
            return f"{r['name']} ({v:.3f})"

        lines += [
            f"Best of the real+sim models: Laboro accuracy {best('accuracy', 'laboro_val')}, OK/NG rotten/sound "
            f"{best('rotten_vs_sound', 'okng_val')}, simulated accuracy {best('accuracy', 'sim_val')}.",
            "",
        ]
    def find(training: str, kind: str, fs: str) -> dict | None:
        return next((r for r in res["runs"] if r["training"] == training and r["model"] == kind and r["features"] == fs), None)

    def acc(r: dict, vn: str) -> float:
        return r["val"][vn]["accuracy"] if vn != "okng_rs" else r["val"]["okng_val"]["rotten_vs_sound"]["accuracy"]

    raw, ct, real = find("real+sim", "lr", "raw16"), find("real+sim", "lr", "colour_texture"), find("real", "lr", "colour_texture")
    if raw and ct:
        lines += [f"Features, LR: the paper's raw 16 x 16 crop scores {acc(raw, 'laboro_val'):.3f} on Laboro, "
                  f"{acc(raw, 'okng_rs'):.3f} rotten/sound and {acc(raw, 'sim_val'):.3f} on simulated fruit; colour + texture "
                  f"statistics {acc(ct, 'laboro_val'):.3f}, {acc(ct, 'okng_rs'):.3f} and {acc(ct, 'sim_val'):.3f}.", ""]
    if real and ct:
        lines += [f"Simulated fruit in training (LR, colour_texture): Laboro {acc(real, 'laboro_val'):.3f} -> {acc(ct, 'laboro_val'):.3f}, "
                  f"rotten/sound {acc(real, 'okng_rs'):.3f} -> {acc(ct, 'okng_rs'):.3f}, simulated {acc(real, 'sim_val'):.3f} -> "
                  f"{acc(ct, 'sim_val'):.3f} (without -> with).", ""]
    default = next((r for r in flat if r["model"] == "lr" and r["features"] == "colour_texture"), None)
    if default:
        lv = default["val"]["laboro_val"]
        conf = lv["confusion"]
        lines += [
            f"The real+sim `{default['name']}` ({default['model_bytes']} bytes; the shipped default when this was measured, "
            "before the white balance; the shipped models now: section \"Robustness to the light\") on Laboro val, confusion "
            "(rows: truth ripe / half_ripe / unripe; columns: predicted ripe / half_ripe / unripe / rotten): "
            + "; ".join(" ".join(str(x) for x in conf[i]) for i in range(3))
            + f". Per-class recall: " + ", ".join(f"{k} {lv['per_class'][k]['recall']:.3f}" for k in LABELS[:3]) + ".",
            "",
        ]
    return "\n".join(lines)


def write_results(md: str, quiet: bool = False) -> None:
    """Replace (or append) the '## Ripeness classification' section of docs/RESULTS.md."""
    path = ROOT / "docs" / "RESULTS.md"
    text = path.read_text() if path.is_file() else "# Results\n"
    start = text.find("## Ripeness classification")
    if start < 0:
        text = text.rstrip("\n") + "\n\n" + md
    else:
        nxt = text.find("\n## ", start + 5)
        text = text[:start] + md + ("" if nxt < 0 else "\n" + text[nxt + 1 :])
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    if not quiet:
        print(f"updated {path}")


if __name__ == "__main__":
    main()
