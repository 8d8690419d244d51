"""The robot's behaviour, for any robot: look from the viewpoints, map, decide, pick, again.

- :mod:`p2ag.harvest.robot`: the :class:`Robot` protocol (move the camera, capture a frame, say
  whether the tool reaches a pose, execute a plan) and its :class:`PickReport`;
- :mod:`p2ag.harvest.observe`: :func:`observe_views`, one look from a set of viewpoints through
  the per-view perception into a semantic map (used by the loop, ``p2ag plan``, ``p2ag bench``
  and the demo);
- :mod:`p2ag.harvest.viewpoints`: where to look from: the :class:`ViewpointSource` protocol, fixed
  spheres (the paper's quarter sphere, ``sphere8``), random views and the next-best-view planner,
  and :func:`observe_source`, one look with a source;
- :mod:`p2ag.harvest.policy`: what to pick: :class:`MapPolicy` (the paper's: four views, the map,
  the pick model, the grasp planner) and :class:`DirectPolicy` (the baseline: one look, nearest
  fruit labelled ripe);
- :mod:`p2ag.harvest.loop`: :class:`HarvestLoop`, the cycle of look, decide, re-decide when the
  arm refuses, pick, remember failures, until "no pick";
- :mod:`p2ag.harvest.records`: the typed records of a run (:class:`CycleRecord`, :class:`PickReport`);
- :mod:`p2ag.harvest.replay`: :class:`ReplayRobot`, a robot that replays recorded views.

Robots: :class:`p2ag.sim.robot.SimRobot` (MuJoCo), :class:`ReplayRobot`; a ROS 2 arm later.
Nothing here knows the simulator or its ground truth.
"""
