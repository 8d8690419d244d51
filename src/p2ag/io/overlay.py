"""Overlay pictures in the style of the paper's Figures 4 and 5.

Each fruit gets its mask tinted in its label's colour (or a distinct colour when there is no
label), its outline, a dot at the bounding-box centre, and a text with its label and 3D
coordinate (base frame when known, else camera frame).
"""

from __future__ import annotations

from typing import Protocol, Sequence

import cv2
import numpy as np

from p2ag.types import Frame, Fruit, FruitObservation, Instances

LABEL_COLOURS = {  # RGB
    "ripe": (230, 40, 40),
    "half_ripe": (255, 160, 30),
    "unripe": (60, 200, 60),
    "rotten": (140, 90, 40),
}
_PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207)]


def colour_for(obs: FruitObservation) -> tuple[int, int, int]:
    if obs.label in LABEL_COLOURS:
        return LABEL_COLOURS[obs.label]
    return _PALETTE[obs.id % len(_PALETTE)]


def _put_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float, colour: tuple[int, int, int]) -> None:
    thick = max(1, int(round(scale * 2)))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick, cv2.LINE_AA)


def fruit_caption(obs: FruitObservation, extra: str | None = None) -> list[str]:
    """Text lines drawn beside a fruit: label and probability, then the 3D coordinate."""
    lines = []
    if obs.label is not None:
        p = (obs.label_probs or {}).get(obs.label)
        lines.append(f"{obs.label}" + (f" {p:.2f}" if p is not None else ""))
    xyz = obs.xyz_base_m if obs.xyz_base_m is not None else obs.xyz_camera_m
    if xyz is not None:
        lines.append("({:.3f}, {:.3f}, {:.3f})".format(*np.asarray(xyz)))
    if extra:
        lines.append(extra)
    return lines


def draw_overlay(
    rgb: np.ndarray,
    observations: list[FruitObservation],
    masks: np.ndarray | None = None,
    alpha: float = 0.45,
    extras: dict[int, str] | None = None,
    show_text: bool = True,
) -> np.ndarray:
    """RGB uint8 picture of the frame with every fruit drawn on it.

    ``masks`` is the (N, H, W) array the observations were measured from (observation ``id``
    indexes it); ``extras`` adds one line of text per fruit id (e.g. a pick probability).
    """
    out = rgb.copy()
    h, w = out.shape[:2]
    scale = max(0.55, min(1.2, w / 1100))
    if masks is not None and len(observations):
        tint = out.astype(np.float32)
        for obs in observations:
            m = masks[obs.id]
            tint[m] = (1 - alpha) * tint[m] + alpha * np.asarray(colour_for(obs), np.float32)
        out = tint.astype(np.uint8)
        for obs in observations:
            contours, _ = cv2.findContours(masks[obs.id].astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(out, contours, -1, colour_for(obs), max(1, int(2 * scale)), cv2.LINE_AA)
    for obs in observations:
        x1, y1, x2, y2 = np.asarray(obs.bbox_xyxy, dtype=float)
        colour = colour_for(obs)
        if masks is None:
            cv2.rectangle(out, (int(x1), int(y1)), (int(x2) - 1, int(y2) - 1), colour, max(1, int(2 * scale)))
        cx, cy = int(round((x1 + x2 - 1) / 2)), int(round((y1 + y2 - 1) / 2))
        r = max(2, int(4 * scale))
        cv2.circle(out, (cx, cy), r + 1, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(out, (cx, cy), r, (255, 255, 255), -1, cv2.LINE_AA)
        if not show_text:
            continue
        lines = fruit_caption(obs, (extras or {}).get(obs.id))
        line_h = int(22 * scale) + 4
        ty = int(y1) - 4 - line_h * (len(lines) - 1)
        if ty < line_h:
            ty = int(y2) + line_h
        tx = int(min(max(0, x1), max(0, w - 10)))
        for k, text in enumerate(lines):
            _put_text(out, text, (tx, min(h - 4, ty + k * line_h)), scale * 0.7, (255, 255, 255))
    return out


def depth_picture(depth_m: np.ndarray | None, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A colour picture of metric depth (near = warm), black where there is no reading."""
    if depth_m is None:
        return np.zeros(tuple(shape or (1, 1)) + (3,), np.uint8)
    d = np.asarray(depth_m, np.float32)
    valid = np.isfinite(d) & (d > 0)
    out = np.zeros(d.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(d[valid], [2, 98])
        norm = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
        col = cv2.applyColorMap((255 * (1 - norm)).astype(np.uint8), cv2.COLORMAP_TURBO)
        out = cv2.cvtColor(col, cv2.COLOR_BGR2RGB)
        out[~valid] = 0
    return out


class ViewCapture(Protocol):
    """One view of a look, as :func:`figure5` reads it (:class:`p2ag.harvest.observe.ViewCapture`)."""

    name: str
    frame: Frame
    instances: Instances
    observations: list[FruitObservation]


def figure5(captures: Sequence[ViewCapture], fruits: Sequence[Fruit], scale: float = 0.75) -> np.ndarray:
    """The paper's Figure 5 as a grid: 3 rows (image, segmentation with labels, depth with 3D
    coordinates and pick probability) x one column per view. ``captures``: objects with ``name``,
    ``frame``, ``instances`` and ``observations`` (:class:`p2ag.harvest.observe.ViewCapture`)."""
    fruit_of = {}
    for f in fruits:
        for o in f.observations:
            fruit_of[id(o)] = f
    rows: list[list[np.ndarray]] = [[], [], []]
    for cap in captures:
        rgb = cap.frame.rgb
        masks = cap.instances.masks
        rows[0].append(rgb)
        rows[1].append(draw_overlay(rgb, cap.observations, masks=masks, show_text=False) if len(cap.observations) else rgb.copy())
        extras = {}
        for o in cap.observations:
            f = fruit_of.get(id(o))
            if f is not None:
                p = f.pick_probability
                extras[o.id] = f"fruit {f.id}" + ("" if p is None else f" pick {p:.2f}")
        depth_obs = [o for o in cap.observations]
        rows[2].append(draw_overlay(depth_picture(cap.frame.depth_m, rgb.shape[:2]), depth_obs, masks=None, extras=extras, alpha=0.0))
    h, w = captures[0].frame.rgb.shape[:2]
    tiles = []
    for r, row in enumerate(rows):
        line = []
        for c, img in enumerate(row):
            img = cv2.resize(img, (int(w * scale), int(h * scale)), interpolation=cv2.INTER_AREA)
            label = f"{captures[c].name}" if r == 0 else ("segmentation + labels" if r == 1 else "depth, xyz (base) + pick p")
            cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
            line.append(img)
        tiles.append(np.concatenate(line, axis=1))
    return np.concatenate(tiles, axis=0)
