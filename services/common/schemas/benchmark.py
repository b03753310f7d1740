"""Which benchmark an env service serves, on the wire: the ``info`` of env's ready answer
(``GET /readyz``, 200). A client that records what its results were made on (``ifr reproduce``'s
provenance) reads it from there instead of importing env's code."""

from __future__ import annotations

from pydantic import BaseModel, Field


class BenchmarkInfo(BaseModel):
    benchmark_version: str = Field(
        examples=["v2"], description="the benchmark generator's version: scenes, grammar and geometry variants"
    )
    benchmark_seed: int = Field(description="seed of the benchmark the store serves")
    data_dir: str = Field(description="the service's benchmark cache directory")


class EnvReadiness(BaseModel):
    """What a client reads of env's ready answer (the other fields of ``app.Readiness`` are ignored)."""

    status: str
    service: str
    info: BenchmarkInfo
