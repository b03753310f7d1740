"""Helpers of the model-service API tests: inline scenes, auth headers, readiness waits."""

from __future__ import annotations

import time

import numpy as np
from fastapi.testclient import TestClient

from tests.nets._nets_data import cloud


def make_scene(n: int, n_points: int = 128, seed: int = 0) -> dict[str, np.ndarray]:
    """n objects: unit-sized random clouds, centres in a 4 m room, scales in [0.1, 1]."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.5, 0.5, (n, n_points, 3)).astype(np.float32)
    return {
        "points": points,
        "centres": rng.uniform(0, 4, (n, 3)).astype(np.float32),
        "scales": rng.uniform(0.1, 1.0, n).astype(np.float32),
    }


def bearer(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


def wait_ready(client: TestClient, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.get("/readyz").status_code == 200:
            return
        time.sleep(0.05)
    raise AssertionError(f"model service not ready: {client.get('/readyz').json()}")


def learnable_scene(n: int, n_points: int, seed: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """A scene whose relations geometry decides: flat discs trigger every sphere, rods are
    background. Returns (scene arrays, truth bool [N, N])."""
    rng = np.random.default_rng(seed)
    kinds = rng.integers(0, 3, n)
    kinds[:2] = [1, 0]
    clouds = [cloud(int(kind), n_points, rng) for kind in kinds]
    scene = {
        "points": np.stack(clouds),
        "centres": rng.uniform(0, 4, (n, 3)).astype(np.float32),
        "scales": rng.uniform(0.2, 1.0, n).astype(np.float32),
    }
    truth = (kinds[:, None] == 1) & (kinds[None, :] == 0)
    return scene, truth
