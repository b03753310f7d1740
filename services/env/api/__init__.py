"""The environment service's REST routers (``/v1/scenes``, ``/v1/episodes``) and their dependencies."""
