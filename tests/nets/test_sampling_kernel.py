"""The C sampling kernel (services/nets/_sampling.c) against the torch formulation it replaced
(services/nets/reference_sampling.py): trained models and the neighbourhood files on disk were built with
the latter, so any difference, even one sample on one object, is a defect."""

from pathlib import Path

import numpy as np
import pytest
import torch

from services.env.benchmark.store import BenchmarkStore
from services.nets import _sampling  # type: ignore[attr-defined]
from services.nets import reference_sampling as reference
from services.nets.config import NetConfig
from services.nets.pointnet2 import ball_query, farthest_point_sample, index_points
from tests.nets._nets_data import cloud


@pytest.fixture(scope="module")
def benchmark_clouds(data_dir: Path) -> torch.Tensor:
    """Every object of six test scenes, two per room type among the first three."""
    store = BenchmarkStore(data_dir)
    scenes = []
    for room in ("bathroom", "kitchen", "bedroom"):
        scenes += store.list_scenes(room_type=room, split="test")[:2]
    return torch.from_numpy(np.concatenate([np.asarray(store.load(s.scene_id).points) for s in scenes]))


@pytest.mark.parametrize("preset", ["cpu", "paper"])
def test_every_level_equals_the_torch_formulation_on_benchmark_clouds(benchmark_clouds, preset):
    config = NetConfig.preset(preset)
    level = benchmark_clouds
    for npoint, radius in zip(config.sa_npoints, config.sa_radii, strict=True):
        idx = farthest_point_sample(level, npoint)
        assert torch.equal(idx, reference.farthest_point_sample(level, npoint)), f"FPS, {npoint} centres"
        centres = index_points(level, idx)
        groups = ball_query(radius, config.sa_nsample, level, centres)
        assert torch.equal(groups, reference.ball_query(radius, config.sa_nsample, level, centres)), f"ball {radius}"
        level = centres


@pytest.mark.parametrize("simd", [True, False], ids=["avx2", "portable"])
def test_ties_and_odd_sizes_equal_the_torch_formulation(simd):
    # n not a multiple of 8 takes the scalar loop; duplicated points make equal distances, where
    # both must pick the first maximum
    rng = np.random.default_rng(7)
    base = np.stack([cloud(k % 3, 301, rng) for k in range(4)])
    dup = np.concatenate([base[:, :150], base[:, :150], base[:, :4]], axis=1)  # [4, 304, 3]: each point 2-3 times
    for xyz in (torch.from_numpy(base), torch.from_numpy(np.ascontiguousarray(dup))):
        for npoint in (1, 37, xyz.shape[1]):
            assert torch.equal(farthest_point_sample(xyz, npoint, simd), reference.farthest_point_sample(xyz, npoint))
        centres = index_points(xyz, farthest_point_sample(xyz, 20))
        for radius in (0.05, 0.3, 5.0):
            got = ball_query(radius, 8, xyz, centres, simd)
            assert torch.equal(got, reference.ball_query(radius, 8, xyz, centres))


@pytest.mark.parametrize("simd", [True, False], ids=["avx2", "portable"])
def test_where_the_last_bit_of_rounding_decides_it_equals_the_torch_formulation(simd):
    # Built so that rounding decides: a lattice of 0.1 m steps has thousands of distances equal in
    # real arithmetic, which FPS tells apart by their float rounding; a sphere of the ball's radius
    # around the centre puts every point on the ball's boundary. A kernel without torch's fused
    # multiply-adds, or summing in another order, differs on all six lattices and on ~200,000
    # sphere slots (checked by building one). Above 1 centre: with a single centre torch's own
    # matmul sums in another order (checked: 6,199 slots differ), so the formulation is the one of
    # its blocks of centres, which is what every level but the last (1 centre, a ball holding the
    # whole cloud) uses.
    g = np.stack(np.meshgrid(*[np.arange(13)] * 3, indexing="ij"), -1).reshape(-1, 3)[:2048] * 0.1 - 0.6
    lattice = torch.from_numpy(np.stack([g + 0.01 * k for k in range(6)]).astype(np.float32))
    assert torch.equal(farthest_point_sample(lattice, 256, simd), reference.farthest_point_sample(lattice, 256))
    rng = np.random.default_rng(3)
    unit = rng.normal(size=(6, 2048, 3))
    centre = np.array([0.3, -0.2, 0.1])
    sphere = torch.from_numpy((centre + 0.5 * unit / np.linalg.norm(unit, axis=-1, keepdims=True)).astype(np.float32))
    centres = torch.from_numpy(np.tile(centre, (6, 32, 1)).astype(np.float32))
    got = ball_query(0.5, 2048, sphere, centres, simd)
    assert torch.equal(got, reference.ball_query(0.5, 2048, sphere, centres))
    tail = sphere[:, :2045].contiguous()  # the SIMD loop's last 5 points go one by one
    assert torch.equal(ball_query(0.5, 2045, tail, centres, simd), reference.ball_query(0.5, 2045, tail, centres))
    members = torch.tensor([len(set(row.tolist())) for row in got[:, 0]])
    assert (members > 500).all() and (members < 1500).all()  # rounding, not the radius, decided


def test_an_empty_ball_gets_the_top_priority_point_as_in_torch():
    xyz = torch.from_numpy(np.stack([cloud(0, 64, np.random.default_rng(1))]))
    far_away = torch.full((1, 3, 3), 9.0)
    got = ball_query(0.1, 4, xyz, far_away)
    assert torch.equal(got, reference.ball_query(0.1, 4, xyz, far_away))
    assert (got == got[0, 0, 0]).all()


def test_the_kernel_refuses_buffers_of_the_wrong_size():
    xyz = np.zeros((2, 16, 3), dtype=np.float32)
    start, out = np.zeros(2, dtype=np.int64), np.zeros((2, 4), dtype=np.int64)
    with pytest.raises(ValueError, match="xyz"):
        _sampling.fps(xyz, start, out, 2, 17, 4)
    with pytest.raises(ValueError, match="out"):
        _sampling.fps(xyz, start, out, 2, 16, 5)
    with pytest.raises(ValueError, match="start index"):
        _sampling.fps(xyz, np.array([0, 16], dtype=np.int64), out, 2, 16, 4)
    with pytest.raises(ValueError, match="m <= n"):
        _sampling.fps(xyz, start, np.zeros((2, 17), dtype=np.int64), 2, 16, 17)
    order, pw = np.tile(np.arange(16), (2, 1)), np.zeros((2, 16), dtype=np.float32)
    centres, thresh, groups = (
        np.zeros((2, 3, 3), np.float32),
        np.zeros((2, 3), np.float32),
        np.zeros((2, 3, 4), np.int64),
    )
    _sampling.ball_query(xyz, order, pw, centres, thresh, groups, 2, 16, 3, 4)  # the right sizes pass
    with pytest.raises(ValueError, match="thresh"):
        _sampling.ball_query(xyz, order, pw, centres, np.zeros(5, np.float32), groups, 2, 16, 3, 4)
    with pytest.raises(ValueError, match="order"):
        _sampling.ball_query(xyz, order[:, :8].copy(), pw, centres, thresh, groups, 2, 16, 3, 4)
    order[1, 5] = 16
    with pytest.raises(ValueError, match="out of range"):
        _sampling.ball_query(xyz, order, pw, centres, thresh, groups, 2, 16, 3, 4)
    with pytest.raises(TypeError):  # read-only output
        _sampling.fps(xyz, start, b"\0" * 64, 2, 16, 4)
