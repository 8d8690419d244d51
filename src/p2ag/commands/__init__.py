"""The command layer: what the ``p2ag`` command orchestrates, one module per command.

- :mod:`~p2ag.commands.run` - ``p2ag run`` (frame folder, ROS bag, RealSense);
- :mod:`~p2ag.commands.plan` - ``p2ag plan`` (recorded views: map and decision, no arm);
- :mod:`~p2ag.commands.demo` - ``p2ag demo`` (a simulated plant end to end);
- :mod:`~p2ag.commands.simulate` - ``p2ag simulate`` (rendered frame folders and bags);
- :mod:`~p2ag.commands.train` - ``p2ag train pick``; :mod:`~p2ag.commands.classifier` - ``p2ag train
  classifier`` and ``p2ag eval classification``;
- :mod:`~p2ag.commands.evaluate` - ``p2ag eval harvest``; :mod:`~p2ag.commands.bench` - ``p2ag bench``.

``p2ag batch`` is :mod:`p2ag.batch` (its own engines and workers). This layer sits above every
domain package and below :mod:`p2ag.cli`, which only parses options and prints. The domain
packages take typed options; the choice lists they check against are in :mod:`p2ag.choices`.
"""
