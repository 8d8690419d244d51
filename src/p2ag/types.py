"""The data passed between pipeline stages: plain dataclasses of numpy arrays.

Conventions (see docs/DESIGN.md):

- metres, radians, seconds;
- pixel (u, v): u right, v down, origin at the centre of the top-left pixel (OpenCV);
- camera frame: OpenCV optical frame (x right, y down, z forward); robot base frame: z up;
- ``T_a_b`` is a 4x4 matrix mapping points in frame b to frame a;
- depth in memory: float32 metres, 0 or NaN means no reading;
- images: RGB uint8 (H, W, 3); masks bool (N, H, W); boxes float32 (N, 4) xyxy, where
  x2/y2 are exclusive pixel edges (last column + 1), as COCO and ``cv2.boundingRect``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, TypedDict

import numpy as np

from p2ag.errors import InputError


# --------------------------------------------------------------------------- camera
MAX_IMAGE_SIDE = 1 << 20
"""The longest image side (pixels) a camera may declare."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted image (pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value) and value > 0):
                raise InputError(f"camera intrinsic '{name}' must be a positive number, got {value!r}")
        for name in ("cx", "cy"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value)):
                raise InputError(f"camera intrinsic '{name}' must be a finite number, got {value!r}")
        if int(self.width) != self.width or int(self.height) != self.height:
            raise InputError(f"camera width/height must be whole numbers, got {self.width}x{self.height}")

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.width), int(self.height)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "camera") -> "CameraIntrinsics":
        """Read ``{"fx","fy","cx","cy","width","height"}``; raises InputError naming ``source``."""
        if not isinstance(data, Mapping):
            raise InputError("camera must be a JSON object with fx, fy, cx, cy, width, height", source)
        missing = [k for k in ("fx", "fy", "cx", "cy", "width", "height") if k not in data]
        if missing:
            raise InputError(f"missing camera intrinsic(s): {', '.join(missing)}", source)
        values = {}
        for k in ("fx", "fy", "cx", "cy", "width", "height"):
            v = data[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(f"camera intrinsic '{k}' must be a number, got {v!r}", source)
            values[k] = v
        for k in ("width", "height"):
            if not 0 < values[k] <= MAX_IMAGE_SIDE:
                raise InputError(f"camera intrinsic '{k}' must be a positive number of at most {MAX_IMAGE_SIDE} pixels, "
                                 f"got {values[k]:g}", source)
        try:
            return cls(
                fx=float(values["fx"]),
                fy=float(values["fy"]),
                cx=float(values["cx"]),
                cy=float(values["cy"]),
                width=int(values["width"]) if float(values["width"]).is_integer() else values["width"],
                height=int(values["height"]) if float(values["height"]).is_integer() else values["height"],
            )
        except InputError as exc:
            raise InputError(exc.fault, source) from None

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y_rad: float) -> "CameraIntrinsics":
        """Square pixels, principal point at the image centre, vertical field of view ``fov_y_rad``."""
        f = 0.5 * height / math.tan(0.5 * fov_y_rad)
        return cls(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=int(width), height=int(height))

    def to_dict(self) -> dict[str, float | int]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": int(self.width), "height": int(self.height)}


MAX_TRANSLATION_M = 1e4
"""Largest translation of a pose accepted anywhere (metres): a robot cell is metres wide."""


def validate_rigid_transform(T: Any, source: str = "T") -> np.ndarray:
    """Return ``T`` as a float64 4x4 rigid transform, or raise InputError."""
    try:
        arr = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InputError("transform must be a 4x4 list of numbers", source) from None
    if arr.shape != (4, 4):
        raise InputError(f"transform must be 4x4, got shape {arr.shape}", source)
    if not np.all(np.isfinite(arr)):
        raise InputError("transform holds non-finite values", source)
    if not np.allclose(arr[3], [0, 0, 0, 1], atol=1e-6):
        raise InputError("transform's last row must be [0, 0, 0, 1]", source)
    R = arr[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise InputError("transform's rotation part is not a rotation matrix", source)
    if not np.all(np.abs(arr[:3, 3]) <= MAX_TRANSLATION_M):
        raise InputError(f"transform's translation is more than {MAX_TRANSLATION_M:g} m", source)
    return arr


# --------------------------------------------------------------------------- frames
@dataclass
class Frame:
    """One RGB-D capture: image, optional metric depth, intrinsics and optional camera pose."""

    rgb: np.ndarray
    camera: CameraIntrinsics
    depth_m: np.ndarray | None = None
    T_base_cam: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.rgb.ndim != 3 or self.rgb.shape[2] != 3 or self.rgb.dtype != np.uint8:
            raise InputError(f"rgb must be uint8 (H, W, 3), got {self.rgb.dtype} {self.rgb.shape}", self.name or None)
        h, w = self.rgb.shape[:2]
        if (w, h) != self.camera.size:
            raise InputError(f"image is {w}x{h} but the camera is {self.camera.width}x{self.camera.height}", self.name or None)
        if self.depth_m is not None:
            if self.depth_m.shape != (h, w):
                dh, dw = self.depth_m.shape[:2]
                raise InputError(f"depth is {dw}x{dh} but rgb is {w}x{h}", self.name or None)
            self.depth_m = np.asarray(self.depth_m, dtype=np.float32)
        if self.T_base_cam is not None:
            self.T_base_cam = validate_rigid_transform(self.T_base_cam, self.name or "T_base_cam")

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


# --------------------------------------------------------------------------- instances
@dataclass
class Instances:
    """Instance segmentation of one image: N masks with boxes and scores.

    ``class_ids`` holds the segmenter's own class index per instance (0 = tomato for the
    class-agnostic models); ripeness comes from the classifier, not from here.
    """

    masks: np.ndarray  # bool (N, H, W)
    boxes: np.ndarray  # float32 (N, 4) xyxy
    scores: np.ndarray  # float32 (N,)
    class_ids: np.ndarray | None = None  # int64 (N,)

    def __post_init__(self) -> None:
        self.masks = np.asarray(self.masks)
        if self.masks.ndim != 3:
            raise ValueError(f"masks must be (N, H, W), got shape {self.masks.shape}")
        if self.masks.dtype != bool:
            self.masks = self.masks.astype(bool)
        n = self.masks.shape[0]
        self.boxes = np.asarray(self.boxes, dtype=np.float32).reshape(-1, 4)
        self.scores = np.asarray(self.scores, dtype=np.float32).reshape(-1)
        if self.class_ids is None:
            self.class_ids = np.zeros(n, dtype=np.int64)
        self.class_ids = np.asarray(self.class_ids, dtype=np.int64).reshape(-1)
        if self.boxes.shape != (n, 4):
            raise ValueError(f"boxes must be ({n}, 4), got {self.boxes.shape}")
        if self.scores.shape != (n,) or self.class_ids.shape != (n,):
            raise ValueError(f"scores and class_ids must have length {n}")

    def __len__(self) -> int:
        return int(self.masks.shape[0])

    def __getitem__(self, index: Any) -> "Instances":
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        return Instances(self.masks[index], self.boxes[index], self.scores[index], self.class_ids[index])

    def non_empty(self) -> "Instances":
        """The instances whose mask has at least one pixel (a segmenter never returns an empty one)."""
        keep = self.masks.reshape(len(self), -1).any(axis=1) if len(self) else np.zeros(0, bool)
        return self if keep.all() else self[np.flatnonzero(keep)]

    @property
    def image_size(self) -> tuple[int, int]:
        """(height, width) of the masks."""
        return int(self.masks.shape[1]), int(self.masks.shape[2])

    @classmethod
    def empty(cls, height: int, width: int) -> "Instances":
        return cls(np.zeros((0, height, width), bool), np.zeros((0, 4), np.float32), np.zeros(0, np.float32))

    @classmethod
    def from_masks(cls, masks: np.ndarray, scores: np.ndarray | None = None, class_ids: np.ndarray | None = None) -> "Instances":
        """Build instances from masks, computing each box from its mask; empty masks are dropped."""
        masks = np.asarray(masks, dtype=bool)
        keep = masks.reshape(masks.shape[0], -1).any(axis=1)
        masks = masks[keep]
        boxes = np.zeros((masks.shape[0], 4), np.float32)
        for i, m in enumerate(masks):
            rows = np.flatnonzero(m.any(axis=1))
            cols = np.flatnonzero(m.any(axis=0))
            boxes[i] = (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
        sc = np.ones(masks.shape[0], np.float32) if scores is None else np.asarray(scores, np.float32)[keep]
        ci = None if class_ids is None else np.asarray(class_ids, np.int64)[keep]
        return cls(masks, boxes, sc, ci)


# --------------------------------------------------------------------------- measurements
DEPTH_SOURCES = ("centroid", "mask_median")


@dataclass
class PixelColourSample:
    """An even sample of one mask's pixels: ``uv`` (M, 2) float32 pixel coordinates (column, row),
    ``hsv`` (M, 3) uint8 their OpenCV HSV colour and ``red`` (M,) bool, whether each is red to orange
    (:func:`p2ag.classification.features.coloured_pixels`). The semantic map lays it onto the fused
    fruit's sphere (:func:`p2ag.mapping.surface_colour.surface_coloured_share`)."""

    uv: np.ndarray
    hsv: np.ndarray
    red: np.ndarray


@dataclass
class FruitObservation:
    """Everything measured for one fruit in one view.

    Fields that cannot be known (no depth, no camera pose) are None.
    """

    id: int
    view: str
    bbox_xyxy: np.ndarray  # (4,) float
    score: float
    area_px: float  # m00
    centroid_px: np.ndarray  # (2,) (u, v) = (m10/m00, m01/m00)
    depth_m: float | None = None
    depth_source: str | None = None  # "centroid" | "mask_median" | None
    valid_depth_px: int = 0
    xyz_camera_m: np.ndarray | None = None  # (3,) surface point on the centroid ray
    xyz_base_m: np.ndarray | None = None  # (3,)
    width_m: float | None = None  # distance between the back-projected ends of the centroid row
    width_ends_camera_m: np.ndarray | None = None  # (2, 3) left and right ends
    width_ends_base_m: np.ndarray | None = None  # (2, 3)
    #: share of the mask's outline that is the fruit's own edge, not hidden by something in front or the
    #: image border (p2ag.geometry.silhouette.free_edge_share); None without depth
    edge_free_share: float | None = None
    #: radius (m) of the sphere whose silhouette is the smallest circle enclosing the mask (a partial mask
    #: keeps it where it shrinks the width); None without depth
    enclosing_radius_m: float | None = None
    #: pixels between the mask and the nearest image edge (0: the mask touches it, so the image cuts the fruit
    #: off there); None for an empty mask
    border_px: int | None = None
    points_camera_m: np.ndarray | None = None  # (M, 3) sample of the masked surface points, camera frame
    points_base_m: np.ndarray | None = None  # (M, 3) the same points in the base frame (None without a pose)
    label: str | None = None
    label_probs: dict[str, float] | None = None
    #: share of the mask's pixels that are red to orange (p2ag.classification.features.coloured_pixel_share);
    #: set with the label, None without a classifier
    coloured_px_share: float | None = None
    #: share of the mask's skin pixels that are dark, as rot's brown patches are
    #: (p2ag.classification.features.dark_skin_share, from the colour sample); set with the label, None without one
    dark_px_share: float | None = None
    #: the mask's pixels sampled with their colour (set with the label, None without a classifier); not in the JSON
    colour_sample: PixelColourSample | None = field(default=None, repr=False)
    mask: np.ndarray | None = field(default=None, repr=False)  # (H, W) bool
    not_mapped: str | None = None  # why the semantic map left this detection out (depth outside the working range, none)

    def to_json(self) -> dict[str, Any]:
        """The per-fruit record of ``p2ag run``'s JSON (keys are a public format)."""

        def vec(a: np.ndarray | None, nd: int = 4) -> list[float] | None:
            return None if a is None else [round(float(x), nd) for x in np.asarray(a).reshape(-1)]

        out: dict[str, Any] = {
            "id": int(self.id),
            "bbox_xyxy": vec(self.bbox_xyxy, 2),
            "score": round(float(self.score), 4),
            "area_px": float(self.area_px),
            "centroid_px": vec(self.centroid_px, 2),
            "depth_m": None if self.depth_m is None else round(float(self.depth_m), 5),
            "depth_source": self.depth_source,
            "xyz_camera_m": vec(self.xyz_camera_m, 5),
            "xyz_base_m": vec(self.xyz_base_m, 5),
            "width_m": None if self.width_m is None else round(float(self.width_m), 5),
            "edge_free_share": None if self.edge_free_share is None else round(float(self.edge_free_share), 3),
            "enclosing_radius_m": None if self.enclosing_radius_m is None else round(float(self.enclosing_radius_m), 5),
            "border_px": self.border_px,
        }
        if self.label is not None:
            out["label"] = self.label
            out["label_probs"] = {k: round(float(v), 4) for k, v in (self.label_probs or {}).items()}
            if self.coloured_px_share is not None:
                out["coloured_px_share"] = round(float(self.coloured_px_share), 3)
            if self.dark_px_share is not None:
                out["dark_px_share"] = round(float(self.dark_px_share), 3)
        if self.not_mapped is not None:
            out["not_mapped"] = self.not_mapped
        return out


class ViewFacts(TypedDict):
    """One view's evidence for a map fruit (``per_view`` of :class:`Fruit` and of ``map.json``)."""

    area_px: float
    valid_depth_px: int
    valid_depth_frac: float
    score: float
    depth_m: float | None
    visibility: float | None
    label: str | None
    fit: str


@dataclass
class Fruit:
    """One fruit of the semantic map, fused over views (base frame)."""

    id: int
    center_base_m: np.ndarray  # (3,)
    radius_m: float
    label: str
    label_probs: dict[str, float]
    observations: list[FruitObservation] = field(default_factory=list)
    pick_probability: float | None = None
    #: what the fusion found, per view that saw the fruit
    per_view: dict[str, ViewFacts] = field(default_factory=dict)
    visibility: float | None = None  # the best view's visible share of the fruit's disc (0..1)
    width_m: float | None = None  # median measured width over the views
    fit_rms_m: float | None = None  # rms of the sphere fit (None: no fit, the centre is from the points)
    n_fitted: int = 0  # views whose points went into the fit
    dist_to_points_m: float | None = None  # from the centre to the nearest observed 3D point
    position: str | None = None  # how the centre was bounded (semantic_map: a note, None when not needed)
    best_view: str | None = None  # the view of the largest visibility (then area)
    #: the fruit's size from its masks' outlines, at least radius_m: half the width of the views that show its
    #: whole outline (median), else the largest p2ag.mapping.semantic_map.outline_radius of its partial views
    #: (every mask lies within the fruit's silhouette). A partly hidden fruit's sphere fit takes the small
    #: radius of the chord it sees; this one does not shrink with what hides it
    outline_radius_m: float | None = None
    #: the fruit's radius across (horizontal), where the gripper's fingers meet it: the equatorial radius of a
    #: spheroid fitted (stem axis vertical) to the points of its views, when that fit is close to the points and
    #: to the sphere's radius (p2ag.mapping.semantic_map.SemanticMap, ``MapConfig.grip_fit``); else None, and
    #: :attr:`holding_radius_m` is ``radius_m``. Fitted for fruit labelled ripe only (the only pick candidates)
    grip_radius_m: float | None = None
    #: the share of its surface (outside the calyx's cap) that shows colour, as its views' pixels laid onto its
    #: sphere tell it, in bands of height about the base frame's vertical (the stem axis of a hanging tomato;
    #: p2ag.mapping.surface_colour); the rule the fruit's class is cut on (Laboro: ripe at 0.90). None: no view
    #: sampled its colour
    surface_coloured_share: float | None = None
    #: the share of those bands (equal areas) that some view saw; the others take the nearest seen band's colour
    surface_observed_share: float | None = None
    #: whether some view saw its shoulders (the top band, round the calyx: the last part to colour)
    surface_shoulders_seen: bool | None = None
    #: the surface share's lower bound: the bands above the highest seen one taken green (p2ag.mapping.surface_colour)
    surface_lower_share: float | None = None

    @property
    def coloured_px_share(self) -> float | None:
        """The share of red-to-orange pixels over its views' masks, weighted by mask area
        (:attr:`FruitObservation.coloured_px_share`); None when no view measured it."""
        pairs = [(float(o.area_px), float(o.coloured_px_share)) for o in self.observations
                 if o.coloured_px_share is not None and o.area_px > 0]
        area = sum(a for a, _ in pairs)
        return None if area <= 0 else sum(a * c for a, c in pairs) / area

    @property
    def dark_px_share(self) -> float | None:
        """The median over its views of their share of dark skin pixels (rot's patches,
        :attr:`FruitObservation.dark_px_share`): one view's shadow or leaf does not make it, rot's patches show
        from most sides; None when no view measured it."""
        shares = [float(o.dark_px_share) for o in self.observations if o.dark_px_share is not None]
        return float(np.median(shares)) if shares else None

    @property
    def holding_radius_m(self) -> float:
        """The radius the gripper's range is checked against: ``grip_radius_m`` when measured, else ``radius_m``."""
        return float(self.grip_radius_m) if self.grip_radius_m is not None else float(self.radius_m)

    @property
    def views(self) -> list[str]:
        return sorted({o.view for o in self.observations})

    @property
    def n_views(self) -> int:
        """How many views saw the fruit."""
        return len(self.per_view) or len(self.views)


@dataclass
class HarvestPlan:
    """The decision: which fruit to pick and how, or "no pick" (``fruit_id`` None)."""

    fruit_id: int | None
    probability: float
    reason: str = ""
    viewpoint: str | None = None
    grasp_center_base_m: np.ndarray | None = None
    approach_dir_base: np.ndarray | None = None
    T_base_pregrasp: np.ndarray | None = None
    T_base_grasp: np.ndarray | None = None
    reachable: bool | None = None
    target_radius_m: float | None = None  # expected fruit radius (the gripper opens to fit it)

    @property
    def pick(self) -> bool:
        return self.fruit_id is not None
