"""Typed clients, one module per service; they return the shared wire models."""
