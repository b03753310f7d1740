"""Training jobs: records in Redis (``records``), the in-service runner that starts one worker process
at a time (``runner``), and the worker process itself (``worker``)."""
