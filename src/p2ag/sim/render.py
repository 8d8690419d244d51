"""Rendering the wrist camera: RGB, metric depth (ideal, noisy or stereo) and fruit ids per pixel.

Shadows and reflections are off; the camera pose used for rendering is the forward kinematics
of the arm, and it is the ground truth ``T_base_cam`` returned with every render.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from p2ag.sim.build import DEPTH_MODES, STEREO_BASELINE_M
from p2ag.sim.gl import GLContextError, gl_fault, mujoco
from p2ag.sim.sensors import camera_effects as apply_camera_effects
from p2ag.sim.sensors import noisy_depth, stereo_depth
from p2ag.types import CameraIntrinsics
from p2ag.sim.world import MjWorld


@dataclass
class RenderResult:
    """One rendered view. ``instance_ids`` holds the fruit id per pixel (0 = none)."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, 0 = no reading
    instance_ids: np.ndarray  # (H, W) uint16
    T_base_cam: np.ndarray  # (4, 4)
    camera: CameraIntrinsics
    depth_mode: str
    depth_ideal_m: np.ndarray | None = None  # the ideal depth (always rendered)
    rgb_right: np.ndarray | None = None  # stereo partner image (stereo mode)



class WristCamera:
    """The renderers of one world (one per image size) and the passes that read them."""

    def __init__(self, world: MjWorld):
        self.world = world
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._scene_option = mujoco.MjvOption()

    def renderer(self, width: int, height: int) -> "mujoco.Renderer":
        key = (int(width), int(height))
        if key not in self._renderers:
            try:
                r = mujoco.Renderer(self.world.model, height=key[1], width=key[0])
            except Exception as exc:  # noqa: BLE001 - GL failures come in many types
                raise GLContextError(gl_fault(exc)) from None
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            self._renderers[key] = r
        return self._renderers[key]

    def set_fov(self, camera: CameraIntrinsics) -> None:
        if abs(camera.fx - camera.fy) > 1e-6 * camera.fx or abs(camera.cx - (camera.width - 1) / 2) > 1e-6 or abs(camera.cy - (camera.height - 1) / 2) > 1e-6:
            raise ValueError("the simulator renders square pixels with a centred principal point: use CameraIntrinsics.from_fov")
        fovy = math.degrees(2 * math.atan(0.5 * camera.height / camera.fy))
        self.world.model.cam_fovy[self.world.camera_id] = fovy
        self.world.model.cam_fovy[self.world.camera_right_id] = fovy

    def render_pass(self, r, cam_id: int, kind: str) -> np.ndarray:
        if kind == "depth":
            r.enable_depth_rendering()
        elif kind == "seg":
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.world.data, camera=cam_id, scene_option=self._scene_option)
            return r.render()
        finally:
            if kind == "depth":
                r.disable_depth_rendering()
            elif kind == "seg":
                r.disable_segmentation_rendering()

    def ids_from_seg(self, seg: np.ndarray) -> np.ndarray:
        w = self.world
        gid = seg[..., 0]
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (gid >= 0)
        return np.where(is_geom, w.geom_fruit_id[np.clip(gid, 0, w.model.ngeom)], 0).astype(np.uint16)

    def depth_and_ids(self, r, separate_passes: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Ideal depth (m, 0 = none) and fruit ids per pixel. MuJoCo renders depth with the
        segmentation colours on, so both come from one pass: the depth through the Renderer, the
        id colours read back from the same framebuffer (``separate_passes`` renders twice, the
        plain public-API way, which gives the same ids)."""
        w = self.world
        far = 0.95 * w.model.vis.map.zfar * w.model.stat.extent
        one_pass = not separate_passes and hasattr(r, "_rect") and hasattr(r, "_mjr_context")
        r.enable_depth_rendering()
        try:
            r.update_scene(w.data, camera=w.camera_id, scene_option=self._scene_option)
            depth = r.render().astype(np.float32)
            if one_pass:
                buf = np.empty((r.height, r.width, 3), dtype=np.uint8)
                mujoco.mjr_readPixels(buf, None, r._rect, r._mjr_context)
                buf = np.flipud(buf)
                segimage = buf[..., 0].astype(np.int64) + (buf[..., 1].astype(np.int64) << 8) + (buf[..., 2].astype(np.int64) << 16)
                lut = np.zeros(r.scene.ngeom + 2, dtype=np.uint16)
                for g in r.scene.geoms[: r.scene.ngeom]:
                    if g.segid != -1 and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM) and 0 <= g.objid < w.model.ngeom:
                        lut[g.segid + 1] = w.geom_fruit_id[g.objid]
                ids = lut[np.clip(segimage, 0, lut.size - 1)]
        finally:
            r.disable_depth_rendering()
        if not one_pass:
            ids = self.ids_from_seg(self.render_pass(r, w.camera_id, "seg"))
        depth[~np.isfinite(depth) | (depth > far)] = 0.0
        return depth, ids

    def render(self, camera: CameraIntrinsics, depth_mode: str = "ideal", rng: np.random.Generator | None = None,
               camera_effects: bool = False) -> RenderResult:
        """RGB, depth (``ideal`` | ``noisy`` | ``stereo``) and fruit ids from the wrist camera.

        ``rng`` drives the sensor noise (noisy depth, camera effects); ``camera_effects`` adds
        exposure / white-balance error, occasional blur and sensor noise to the RGB image(s)
        (:func:`p2ag.sim.sensors.camera_effects`), before stereo matching.
        """
        w = self.world
        if depth_mode not in DEPTH_MODES:
            raise ValueError(f"depth mode must be one of {DEPTH_MODES}, got {depth_mode!r}")
        self.set_fov(camera)
        mujoco.mj_forward(w.model, w.data)
        r = self.renderer(camera.width, camera.height)
        rgb = self.render_pass(r, w.camera_id, "rgb").copy()
        depth, ids = self.depth_and_ids(r)
        rgb_right = None
        if rng is None:
            rng = np.random.default_rng(0)
        if camera_effects:
            rgb = apply_camera_effects(rgb, rng)
        if depth_mode == "ideal":
            out_depth = depth
        elif depth_mode == "noisy":
            out_depth = noisy_depth(depth, rgb, rng)
        else:
            rgb_right = self.render_pass(r, w.camera_right_id, "rgb").copy()
            if camera_effects:
                rgb_right = apply_camera_effects(rgb_right, rng)
            out_depth = stereo_depth(rgb, rgb_right, camera.fx, STEREO_BASELINE_M)
        return RenderResult(rgb, out_depth, ids, w.camera_pose(), camera, depth_mode, depth, rgb_right)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
