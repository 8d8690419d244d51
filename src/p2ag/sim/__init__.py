"""The greenhouse simulator: procedural plants, the MuJoCo scene (robot, wrist camera, IK),
sensor models and dataset writing.

- :mod:`p2ag.sim.plant` - ``generate_plant(seed) -> PlantSpec`` (pure numpy);
- :mod:`p2ag.sim.scene` - ``SimWorld(plant, scene_seed)``: ``move_camera_to``, ``render``; built from
  :mod:`~p2ag.sim.gl` (OpenGL bootstrap), :mod:`~p2ag.sim.assets` (meshes, textures),
  :mod:`~p2ag.sim.build` (the MjSpec and the physics settings), :mod:`~p2ag.sim.ik`, :mod:`~p2ag.sim.render`;
- :mod:`p2ag.sim.robot` - ``SimRobot``: the simulated arm as a :class:`p2ag.harvest.robot.Robot`
  (peduncle physics, force-controlled gripper), and the ground-truth perception for evaluation;
- :mod:`p2ag.sim.oracle` - ground truth for evaluation: true fruit, reach, matching, pick scoring;
- :mod:`p2ag.sim.survey` - labelled rows for the pick models (``p2ag train pick``);
- :mod:`p2ag.sim.sensors` - noisy (ToF / structured light) and stereo (SGBM) depth;
- :mod:`p2ag.sim.truth` - per-view ground truth (visible fraction, boxes, areas);
- :mod:`p2ag.sim.dataset` - ``write_dataset``: the frame folders that ``p2ag simulate`` writes.

Importing this package imports nothing heavy; ``p2ag.sim.gl`` (and so every module that renders) imports mujoco (and sets
``MUJOCO_GL=egl`` unless it is set already).
"""
