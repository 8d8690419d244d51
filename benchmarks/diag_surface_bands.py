"""One fruit's coloured surface share band by band: what each view of the first look lays onto the fused sphere
against the simulator's painted truth, on a TUNING plant.

    .venv/bin/python benchmarks/diag_surface_bands.py PLANT FRUIT [--foliage normal] [--depth ideal]
        [--viewpoints quarter-sphere] [--max-views N]

Prints the fruit's true coloured share and its true share in each of the ten bands of equal area the map uses
(``p2ag.mapping.surface_colour``: about the vertical, outside the calyx's cap; band 0 at the blossom end, band 9
round the calyx: the shoulders), measured on the painted texture in the fruit's own frame (its small tilt is
ignored); the fused fruit's radius and centre error against the truth; then, per view, the sampled skin pixels
that land in each band and the share of them that are red to orange; and the map's estimate. A tool for looking
into the estimate of fruit near the class cut (benchmarks/diag_wrong_picks.py lists them). Refuses held-out
plants (benchmarks/seeds.py).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_harvest_losses  # noqa: E402,F401  (sets MUJOCO_GL)
import numpy as np  # noqa: E402
from bench_map_radius_harvest import first_look_pairs  # noqa: E402
from seeds import held_out  # noqa: E402


def band_edges(n_bands: int) -> np.ndarray:
    from p2ag.mapping.surface_colour import CALYX_CAP_RAD
    return np.linspace(-1.0, math.cos(CALYX_CAP_RAD), n_bands + 1)


def true_bands(colour, radii_m, n_bands: int) -> list[float]:
    """The painted texture's coloured share per band (area-weighted, outside the calyx's cap)."""
    from p2ag.sim import ripening
    coloured = ripening.coloured_mask(colour, radii_m)
    radii_q = tuple(int(round(float(x) * 1e5)) for x in radii_m)
    d, dA, _, visible = ripening._grid(radii_q, coloured.shape[1], coloured.shape[0])
    band = np.clip(np.searchsorted(band_edges(n_bands), d[..., 2], side="right") - 1, 0, n_bands - 1)
    w = dA * visible[:, None]
    return [float((w * coloured)[band == k].sum() / max(w[band == k].sum(), 1e-12)) for k in range(n_bands)]


def view_bands(fruit, view, n_bands: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Per band: the sampled pixels of ``fruit``'s observation in ``view`` that count (as the map counts them,
    :func:`p2ag.mapping.surface_colour.band_pixels`) and the share of them that are red to orange."""
    from p2ag.mapping.surface_colour import band_pixels
    obs = next((o for o in fruit.observations if o.view == view.name), None)
    if obs is None or obs.colour_sample is None or view.T_base_cam is None or view.camera is None:
        return None
    band, _, red = band_pixels(fruit.center_base_m, fruit.radius_m, view.T_base_cam, view.camera, obs.colour_sample,
                               n_bands)
    count = np.bincount(band, minlength=n_bands)
    reds = np.bincount(band, weights=red.astype(float), minlength=n_bands)
    return count, np.where(count > 0, reds / np.maximum(count, 1), np.nan)


def main() -> int:
    from p2ag.mapping.surface_colour import N_BANDS
    from p2ag.sim.config import HarvestConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plant", type=int, help="plant seed (a tuning plant)")
    ap.add_argument("fruit", type=int, help="the fruit's id on that plant (as diag_wrong_picks.py prints it)")
    ap.add_argument("--foliage", default="normal", help="sparse, normal or dense")
    ap.add_argument("--depth", default="ideal", help="ideal or stereo")
    ap.add_argument("--viewpoints", default="quarter-sphere", help="quarter-sphere, sphere8, random8 or nbv (the dense sets: nbv)")
    ap.add_argument("--max-views", type=int, default=None, help="views of a look for nbv / random8 (the dense sets: 8)")
    a = ap.parse_args()
    if held_out(a.plant):
        sys.exit("diag_surface_bands: error: held-out plants are not for diagnosis")
    found = []

    def visit(scorer, look, choice, fruits, gt, pairs):
        truth = {f.id: f for f in scorer.robot.hw.world.plant.fruits}
        if a.fruit not in truth:
            return
        pf = truth[a.fruit]
        print(f"plant {a.plant}, fruit {a.fruit}: {pf.cls}, true coloured share {pf.coloured_share:.3f}, "
              f"radii {np.round(1000 * np.asarray(pf.radii_m), 1)} mm")
        print("true share per band (0 = blossom end .. 9 = shoulders):",
              " ".join(f"{x:.2f}" for x in true_bands(pf.colour, pf.radii_m, N_BANDS)))
        for i, j, _ in pairs:
            if gt[j].id != a.fruit:
                continue
            f = fruits[i]
            found.append(f)
            err = 1000 * (f.center_base_m - gt[j].center)
            print(f"map fruit {f.id}: label {f.label} (p ripe {f.label_probs.get('ripe', 0.0):.2f}), radius "
                  f"{1000 * f.radius_m:.1f} mm, centre error {np.round(err, 1)} mm")
            for view in look.semantic_map.views.values():
                vb = view_bands(f, view, N_BANDS)
                if vb is not None:
                    print(f"  {view.name:<28}" + " ".join(f"{c:3d}:{'  - ' if np.isnan(r) else f'{r:.2f}'}" for c, r in zip(*vb)))
            print(f"  the map's estimate {f.surface_coloured_share}")

    first_look_pairs(a.plant, HarvestConfig(foliage=a.foliage, depth_mode=a.depth, viewpoints=a.viewpoints, max_views=a.max_views),
                     visit)
    if not found:
        print(f"diag_surface_bands: fruit {a.fruit} of plant {a.plant} is in no map fruit of the first look", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
