from __future__ import annotations

import pytest

from tests.cluster.local_cluster import start_cluster


@pytest.fixture(scope="session")
def ray_cluster(tmp_path_factory):
    """The address of a two-node local Ray cluster on loopback (IFR_RAY_ADDRESS is set to it)."""
    yield from start_cluster(tmp_path_factory.mktemp("ray"))
