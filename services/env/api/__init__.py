"""The environment service's REST routers (``/v1/scenes``, ``/v1/episodes``, ``/v1/replay``) and their dependencies."""
