"""The model service's settings: a fresh store and a job start from the default network preset."""

from __future__ import annotations

from services.model.config import ModelSettings
from services.nets.config import DEFAULT_PRESET


def test_cpu_is_the_default_for_jobs_and_a_fresh_store() -> None:
    assert DEFAULT_PRESET == "cpu" and ModelSettings.model_fields["init_preset"].default == "cpu"
