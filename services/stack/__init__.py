"""The local stack without Docker: a private redis-server and the three services as processes,
started and stopped by pid. ``make up`` / ``make down`` and the integration tests use the same code."""
