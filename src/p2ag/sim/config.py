"""The simulated robot's settings: sensor, views, gripper physics and the loop's limits
(:class:`HarvestConfig`), its arm's reach (:func:`sim_grasp_config`) and its per-view pipeline
(:func:`sim_pipeline`, with the classifier calibrated for its camera)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from p2ag.decision.grasp import GraspConfig
from p2ag.models import MODELS_DIR
from p2ag.pipeline import Pipeline
from p2ag.types import CameraIntrinsics

CRATE_Z = -5.0
#: The approach and the pull are straight tool lines, solved by IK every LINE_STEP_M at most.
LINE_STEP_M = 0.01
#: A joint that moves more than this between neighbouring waypoints means a change of configuration.
MAX_JOINT_STEP_RAD = 0.25
#: The ripeness classifier calibrated for the simulated robot's camera and light (trained on its own
#: quarter-sphere views of plants that no evaluation uses; src/p2ag/models/ripeness_MODEL_CARD.md). The
#: pipeline on this robot uses it when it is shipped, as a harvester team would calibrate theirs.
CAMERA_CLASSIFIER = MODELS_DIR / "ripeness_simcam_lr.npz"
#: The simulated robot's segmenter: the float YOLACT, not ``auto``'s int8 copy. The shipped pick model and
#: gate were fitted on the float model's masks, and with stereo depth the int8 copy picked 41 of 69 ripe
#: reachable fruit on tuning plants 200..259 against 43 (ideal depth 14 against 13 of 19 on 200..219;
#: docs/RESULTS.md, "Harvest: the int8 segmenter as the default, tuning and held-out plants").
CAMERA_SEGMENTER = "yolact"


@dataclass
class HarvestConfig:
    """The simulated robot's sensor, views and gripper physics, and the loop's limits."""

    depth_mode: str = "ideal"
    image_size: tuple[int, int] = (640, 480)
    fov_y_deg: float = 58.0
    view_radius_m: float = 0.45
    break_force_per_kg: float = 60.0  # the peduncle gives way above this force per kg of fruit
    break_force_min_n: float = 3.0  # (own weight included; clipped to 3..15 N)
    close_force_n: float = 15.0  # per finger
    approach_s: float = 0.6
    close_s: float = 0.35
    retreat_s: float = 0.8
    max_cycles: int = 12
    #: the loop's other approach directions tried when the arm refuses a plan (HarvestLoop.max_alternatives; 4
    #: before 2026-12-24); a benchmarks' control (benchmarks/bench_border_views.py)
    max_alternatives: int = 16
    finger_clearance_m: float = 0.010  # open the pads this much wider than the expected fruit radius
    min_gt_area_px: int = 40  # gt perception: smaller visible masks are not "seen"
    threshold: float | None = None  # pick threshold (model's own when None)
    confirm: bool = True  # the map loop's confirming look from the pre-grasp pose (p2ag.harvest.confirm)
    #: a close-up fruit under this share of the plan's radius does not move the grasp (ConfirmingLook's own default)
    confirm_min_refine_radius_share: float = 0.5
    targeted_looks: bool = True  # the map loop looks again at fruit the map is unsure of (p2ag.harvest.inspect)
    #: targeted looks per look, and unhelpful ones per fruit and plant (TargetedLook.max_per_look / max_per_fruit)
    targeted_max_per_look: int = 3
    targeted_max_per_fruit: int = 1
    #: the grasp planner's turns and tilts of the approach (GraspConfig.extra_azimuths_deg / extra_elevations_deg;
    #: None: the planner's own); benchmarks' controls (benchmarks/bench_approaches.py)
    approach_azimuths_deg: tuple[float, ...] | None = None
    approach_elevations_deg: tuple[float, ...] | None = None
    #: the map's rule for a view's radius before its sphere fit (MapConfig.radius_prior); a benchmarks' control
    #: (benchmarks/bench_map_radius_harvest.py)
    map_radius_prior: str = "width"
    #: the map's spheroid fit of a ripe fruit's radius across (MapConfig.grip_fit); a benchmarks' control
    #: (benchmarks/bench_grip_radius.py)
    map_grip_fit: bool = True
    #: the map's floor of a ripe fruit's radius across at its views' median radius (MapConfig.grip_views_floor; on);
    #: a benchmarks' control (benchmarks/bench_border_views.py, benchmarks/bench_shoulders.py)
    map_grip_views_floor: bool = True
    scene_seed: int | None = None  # default: the plant seed
    foliage: str = "normal"  # how crowded the plants are (p2ag.sim.plant.FOLIAGE)
    viewpoints: str = "quarter-sphere"  # the map policy's viewpoint source (p2ag.harvest.viewpoints)
    max_views: int | None = None  # views per look of random8 / nbv (default 8)

    @property
    def camera(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_fov(self.image_size[0], self.image_size[1], math.radians(self.fov_y_deg))


def sim_pipeline(threads: int = 2, classifier: Path | None = None, model_path: Path | None = None) -> Pipeline:
    """The per-view pipeline of the simulated robot: the shipped float YOLACT (:data:`CAMERA_SEGMENTER`;
    ``auto`` when it is not shipped) with its class probabilities as scores (no mask re-scoring: the map's
    and the pick gate's thresholds were tuned on those) and no purple-light input correction, and the classifier calibrated for its camera
    (:data:`CAMERA_CLASSIFIER`, else the shipped default), or ``classifier``; ``model_path``: another YOLACT
    ONNX model (e.g. the shipped ``yolact_effl0.onnx``) instead of the shipped default, under the same settings."""
    from p2ag.segmentation.yolact.runtime import DEFAULT_MODEL

    if classifier is None and CAMERA_CLASSIFIER.is_file():
        classifier = CAMERA_CLASSIFIER
    segmenter = CAMERA_SEGMENTER if DEFAULT_MODEL.is_file() else "auto"
    # class scores and the camera's input as they are: what the pick model and gate were tuned on
    return Pipeline.default(segmenter, model_path=model_path, threads=threads, classifier_path=classifier, class_scores=True,
                            purple_balance=False)


def sim_grasp_config(config: HarvestConfig | None = None) -> GraspConfig:
    """Reach limits of the UR5e-like arm of :mod:`p2ag.sim.build`, for a horizontal grasp; the
    approaches' turns and tilts of ``config`` where it sets them."""
    g = GraspConfig(shoulder_base_m=(0.0, 0.0, 0.1625), reach_min_m=0.3, reach_max_m=0.98, standoff_m=0.12,
                    min_height_m=-0.45)
    if config is not None and config.approach_azimuths_deg is not None:
        g = dataclasses.replace(g, extra_azimuths_deg=tuple(float(a) for a in config.approach_azimuths_deg))
    if config is not None and config.approach_elevations_deg is not None:
        g = dataclasses.replace(g, extra_elevations_deg=tuple(float(a) for a in config.approach_elevations_deg))
    return g

