import numpy as np
import torch

from services.nets import reference_sampling
from services.nets.config import NetConfig
from services.nets.pointnet2 import (
    PointNet2Encoder,
    ball_query,
    build_neighbourhoods,
    farthest_point_sample,
    index_points,
    priority_order,
)
from services.nets.reference import ReferenceEncoder
from services.nets.reference_sampling import first_in_ball
from tests.nets._nets_data import cloud, randomise_bn

TINY = NetConfig.tiny()


def _clouds(b: int, n: int, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    return torch.from_numpy(np.stack([cloud(k % 3, n, rng) for k in range(b)]))


def test_fps_spreads_distinct_points_starting_far_from_centroid():
    xyz = _clouds(3, 200)
    idx = farthest_point_sample(xyz, 16)
    assert idx.shape == (3, 16) and idx.dtype == torch.long
    for b in range(3):
        assert len(set(idx[b].tolist())) == 16
        far = (xyz[b] - xyz[b].mean(0)).square().sum(-1).argmax()
        assert idx[b, 0] == far


def test_fps_equals_a_plain_loop():
    xyz = _clouds(3, 300, seed=4)
    idx = farthest_point_sample(xyz, 40)
    for b in range(3):
        pts = xyz[b].double()
        far = int((pts - pts.mean(0)).square().sum(-1).argmax())
        nearest, picked = torch.full((300,), float("inf"), dtype=torch.float64), []
        for _ in range(40):
            picked.append(far)
            nearest = torch.minimum(nearest, (pts - pts[far]).square().sum(-1))
            far = int(nearest.argmax())
        assert idx[b].tolist() == picked


def test_first_in_ball_takes_the_first_k_trues_and_pads_with_the_first():
    inside = np.zeros((4, 10), dtype=bool)
    inside[0, [1, 3, 4, 7, 9]] = True  # more than k
    inside[1, [2, 5]] = True  # fewer than k: padded with the first
    inside[3, :] = True
    out = first_in_ball(inside, 3)
    assert out.tolist() == [[1, 3, 4], [2, 5, 2], [0, 0, 0], [0, 1, 2]]  # row 2 is empty: 0
    full = np.ones((2, 10), dtype=bool)
    assert first_in_ball(full, 4).tolist() == [[0, 1, 2, 3]] * 2  # the all-full fast path


def test_ball_query_is_the_first_k_in_priority_order_within_radius():
    xyz = _clouds(2, 150, seed=3)
    centres = index_points(xyz, farthest_point_sample(xyz, 12))
    idx = ball_query(0.25, 8, xyz, centres)
    order = priority_order(xyz)
    for b in range(2):
        ranked = xyz[b, order[b]].double()
        for s in range(12):
            dist = (ranked - centres[b, s].double()).norm(dim=-1)
            first = order[b, torch.nonzero(dist <= 0.25).flatten()[:8]].tolist()
            assert idx[b, s].tolist() == first + [first[0]] * (8 - len(first))


def test_reference_ball_query_searching_a_prefix_first_answers_as_the_whole_cloud():
    # the torch oracle of the kernel: 1,200 points, nsample 8: the first 256 in priority order are
    # searched first, and a ball with fewer than 8 of them (small radius: many) is searched whole;
    # both kinds must occur here
    xyz = _clouds(2, 1200, seed=5)
    centres = index_points(xyz, farthest_point_sample(xyz, 40))
    order = priority_order(xyz)
    kinds = set()
    for radius in (0.12, 0.3):
        idx = reference_sampling.ball_query(radius, 8, xyz, centres)
        for b in range(2):
            ranked = xyz[b, order[b]].double()
            for s in range(40):
                hits = torch.nonzero((ranked - centres[b, s].double()).norm(dim=-1) <= radius).flatten()
                kinds.add(bool((hits < 256).sum() >= 8))
                first = order[b, hits[:8]].tolist()
                assert idx[b, s].tolist() == first + [first[0]] * (8 - len(first))
    assert kinds == {True, False}


def test_ball_query_takes_points_within_radius_independent_of_order():
    xyz = _clouds(2, 100)
    centres = index_points(xyz, farthest_point_sample(xyz, 10))
    idx = ball_query(0.3, 8, xyz, centres)
    assert idx.shape == (2, 10, 8) and idx.dtype == torch.long
    dist = (index_points(xyz, idx) - centres[:, :, None]).norm(dim=-1)
    assert (dist <= 0.3 + 1e-6).all()
    inside = ((xyz[:, None] - centres[:, :, None]).norm(dim=-1) <= 0.3).sum(-1)  # [2, 10]
    distinct = torch.tensor([[len(set(row.tolist())) for row in b] for b in idx])
    assert torch.equal(distinct, inside.clamp(max=8))  # all of a small ball, 8 distinct of a big one
    perm = torch.randperm(100, generator=torch.Generator().manual_seed(1))
    again = perm[ball_query(0.3, 8, xyz[:, perm], centres)]
    assert torch.equal(again.sort(-1).values, idx.sort(-1).values)
    # a ball with fewer points than nsample repeats its first point
    small = ball_query(10.0, 8, xyz[:, :5], xyz[:, :2])
    assert small.shape == (2, 2, 8) and (small[..., 5:] == small[..., :1]).all()


def test_encoder_shapes_tiny_and_train_mode_backward():
    enc = PointNet2Encoder(TINY)
    xyz = _clouds(4, TINY.n_points)
    out = enc(xyz)
    assert out.shape == (4, TINY.feat_dim) and (out >= 0).all()
    out.sum().backward()
    assert all(p.grad is not None for p in enc.parameters())


def test_encoder_invariant_to_point_order_in_eval():
    enc = PointNet2Encoder(TINY).eval()
    randomise_bn(enc)
    xyz = _clouds(3, TINY.n_points, seed=1)
    perm = torch.randperm(TINY.n_points, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        a, b = enc(xyz), enc(xyz[:, perm])
    assert torch.allclose(a, b, atol=1e-5)


def test_precomputed_neighbourhoods_equal_on_the_fly_and_reference_port():
    enc = PointNet2Encoder(TINY).eval()
    randomise_bn(enc)
    xyz = _clouds(5, TINY.n_points, seed=2)
    nbhd = build_neighbourhoods(xyz, TINY)
    ref = ReferenceEncoder.from_encoder(enc).eval()
    with torch.no_grad():
        a = enc(xyz)
        b = enc(xyz[1:3], nbhd.select(torch.tensor([1, 2])))
        c = ref(xyz)
    assert torch.allclose(a[1:3], b, atol=1e-6)
    assert torch.allclose(a, c, atol=1e-5)


def test_default_config_shapes():
    cfg = NetConfig()
    enc = PointNet2Encoder(cfg).eval()
    xyz = _clouds(2, cfg.n_points)
    nbhd = build_neighbourhoods(xyz, cfg)
    assert [c.shape[1] for c in nbhd.centres] == [512, 128, 32, 1]
    assert all(g.shape[2] == 64 for g in nbhd.groups)
    assert [sa.first.in_features for sa in enc.sa] == [6, 131, 259, 515]
    with torch.no_grad():
        assert enc(xyz, nbhd).shape == (2, 64)
