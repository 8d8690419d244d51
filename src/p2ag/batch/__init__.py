"""Many inputs at once (``p2ag batch``): a local process pool or a Ray cluster, a resumable manifest
and a per-input yield summary. :func:`~p2ag.batch.runner.run_batch` is the command."""
