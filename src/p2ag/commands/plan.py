"""``p2ag plan``: one perception cycle of the paper on recorded views, and the decision.

The recorded frames (a frame folder whose camera.json has a ``T_base_cam`` per frame, or a ROS
bag whose TF gives each colour frame its pose) are the views of a :class:`~p2ag.harvest.replay.ReplayRobot`; the loop's own look and decision run on
them (:class:`~p2ag.harvest.loop.HarvestLoop` with the map policy), nothing is executed. Output:
``NAME.json`` and ``NAME_overlay.png`` per view (as ``p2ag run``, through the same writer), then
``figure5.png``, ``map.json``, ``map.png`` and ``plan.json`` (as ``p2ag demo``; see docs/FORMATS.md),
and ``run.json`` (as ``p2ag run``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import PickModel, resolve_pick_model
from p2ag.errors import InputError
from p2ag.extras import require
from p2ag.harvest.loop import HarvestLoop
from p2ag.harvest.observe import Look
from p2ag.harvest.outputs import CYCLE_FILES, CycleRecording, write_cycle_outputs
from p2ag.harvest.policy import MapPolicy
from p2ag.harvest.replay import ReplayRobot
from p2ag.harvest.viewpoints import recorded_source
from p2ag.io.rerun_log import check_rrd_path
from p2ag.io.rosbag import DEFAULT_MAX_DT_S, read_bag_frames
from p2ag.io.run_output import JSON_SUFFIX, OVERLAY_SUFFIX, RunOutput
from p2ag.commands.run import check_input_options
from p2ag.pipeline import FrameResult, Pipeline, write_result
from p2ag.types import HarvestPlan


PLAN_SUFFIXES = (JSON_SUFFIX, OVERLAY_SUFFIX)


def plan_recorded(robot: ReplayRobot, pipeline: Pipeline, model: PickModel, seed: int = 0, viewpoints: str = "quarter-sphere",
                  max_views: int | None = None) -> tuple[Look, HarvestPlan]:
    """The look and the decision of one cycle on a replayed recording: ``(look, plan)``; ``viewpoints``
    picks among the recorded views (:func:`~p2ag.harvest.viewpoints.recorded_source`)."""
    policy = MapPolicy(model, GraspPlanner(robot.grasp_config), views=robot.view_names)
    source = recorded_source(viewpoints, robot.viewpoints(), max_views, seed=seed)
    loop = HarvestLoop(robot, pipeline, policy, source, max_cycles=1, seed=seed)
    look = loop.look()
    choice, _refused = loop.decide(look)
    return look, choice.plan


def parse_views(text: str | None) -> list[str] | None:
    """``--views left,centre,...`` -> names (None: every frame)."""
    if text is None:
        return None
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise InputError(f"--views must name at least one frame, got {text!r}")
    return names


def open_recording(frames_dir: Path | None = None, bag: Path | None = None, views: Sequence[str] | None = None,
                   rgb_topic: str | None = None, depth_topic: str | None = None, camera_info_topic: str | None = None,
                   base_frame: str | None = None, max_dt_s: float | None = None) -> ReplayRobot:
    """The recorded views of a frame folder or a ROS bag as a :class:`ReplayRobot` (all checked)."""
    check_input_options(frames_dir, bag, rgb_topic, depth_topic, camera_info_topic, base_frame, max_dt_s)
    if frames_dir is not None:
        return ReplayRobot.from_folder(frames_dir, views)
    frames = read_bag_frames(bag, rgb_topic, depth_topic, camera_info_topic, base_frame or "base_link",
                             DEFAULT_MAX_DT_S if max_dt_s is None else max_dt_s)
    if views:
        by_name = {f.name: f for f in frames}
        unknown = [v for v in views if v not in by_name]
        if unknown:
            raise InputError(f"--views names frame(s) {unknown} that are not in the bag (frames: {', '.join(by_name)})", bag)
        frames = [by_name[v] for v in views]
    missing = [f.name for f in frames if f.T_base_cam is None]
    if missing:
        raise InputError(f"no T_base_cam for frame(s) {', '.join(missing[:5])} (no TF chain from --base-frame to the image's "
                         "frame_id at their stamps): views without a camera pose cannot be mapped", bag)
    return ReplayRobot(frames, source=str(bag))


def run_plan(frames_dir: Path | None, out_dir: Path, segmenter: str = "auto", pick_model: str | None = None,
             views: Sequence[str] | None = None, model_path: Path | None = None, classifier_path: Path | None = None,
             threads: int = 2, log: Callable[[str], None] | None = None, bag: Path | None = None,
             rerun_path: Path | None = None, viewpoints: str = "quarter-sphere", max_views: int | None = None,
             **bag_options) -> HarvestPlan:
    """``p2ag plan``: every input is checked before anything is written. The views' files go through
    the one writer of ``p2ag run`` (:class:`~p2ag.io.run_output.RunOutput`: lock, run.json, rollback),
    and so do the cycle's files: a plan that fails leaves nothing half-written."""
    out_dir = Path(out_dir)
    input_path = Path(frames_dir if frames_dir is not None else bag) if (frames_dir is not None or bag is not None) else None
    RunOutput(out_dir, input_path, [], PLAN_SUFFIXES)  # cheap output checks before the long input check
    if bag is not None:
        require("ros", "p2ag plan --bag")
    if rerun_path is not None:
        require("rerun", "p2ag plan --rerun")
        check_rrd_path(Path(rerun_path))
    robot = open_recording(frames_dir, bag, views, **bag_options)
    model = resolve_pick_model(pick_model)  # a bad model file fails before the segmenter loads
    # class scores: the map's single-view rule and the pick gate were tuned on them
    pipeline = Pipeline.default(segmenter, model_path, classifier_path, classify=True, threads=threads, class_scores=True)
    recorded_source(viewpoints, robot.viewpoints(), max_views)  # a bad choice fails before anything is written
    look, plan = plan_recorded(robot, pipeline, model, viewpoints=viewpoints, max_views=max_views)
    meta = {"input": None if input_path is None else str(input_path), "segmenter": pipeline.segmenter.name}
    with RunOutput(out_dir, input_path, [cap.name for cap in look.captures], PLAN_SUFFIXES, meta) as output:
        for cap in look.captures:
            write_result(output, cap.name, FrameResult(cap.frame, cap.instances, cap.observations))
        output.will_write(CYCLE_FILES)
        write_cycle_outputs(out_dir, look, plan, {"pick_model": model.name, "perception": pipeline.description,
                                                  "views": [c.name for c in look.captures], "viewpoints": viewpoints})
        if rerun_path is not None:
            with CycleRecording(rerun_path) as rec:
                rec.log(0, look, plan)
        output.finish(fruit=sum(len(c.observations) for c in look.captures))
    say = log or print
    fruits = look.semantic_map.fruits()
    what = (f"pick fruit {plan.fruit_id} (p = {plan.probability:.2f}, approach from {plan.viewpoint or 'the base'})"
            if plan.pick else f"no pick ({plan.reason})")
    say(f"p2ag plan: {len(look.captures)} view(s), {sum(len(c.observations) for c in look.captures)} observation(s), "
        f"{len(fruits)} fruit in the map -> {what}; results in {out_dir}")
    return plan
