"""The greenhouse simulator: procedural plants, the MuJoCo scene (robot, wrist camera, IK),
sensor models and dataset writing.

- :mod:`p2ag.sim.plant` - ``generate_plant(seed) -> PlantSpec`` (pure numpy);
- :mod:`p2ag.sim.scene` - ``SimWorld(plant, scene_seed)``: ``move_camera_to``, ``render``;
- :mod:`p2ag.sim.sensors` - noisy (ToF / structured light) and stereo (SGBM) depth;
- :mod:`p2ag.sim.truth` - per-view ground truth (visible fraction, boxes, areas);
- :mod:`p2ag.sim.dataset` - ``write_dataset``: the frame folders that ``p2ag simulate`` writes.

Importing this package imports nothing heavy; ``p2ag.sim.scene`` imports mujoco (and sets
``MUJOCO_GL=egl`` unless it is set already).
"""
