"""Overlay pictures in the style of the paper's Figures 4 and 5.

Each fruit gets its mask tinted in its label's colour (or a distinct colour when there is no
label), its outline, a dot at the bounding-box centre, and a text with its label and 3D
coordinate (base frame when known, else camera frame).
"""

from __future__ import annotations

import cv2
import numpy as np

from p2ag.types import FruitObservation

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
