"""Routers of the model service: inference, robot sessions, training jobs, model management."""
