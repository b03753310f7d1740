import torch

from services.nets.br_prior import BRPriorNet, PairHead
from services.nets.config import NetConfig
from tests.nets._nets_data import randomise_bn

TINY = NetConfig.tiny()


def _head() -> PairHead:
    torch.manual_seed(0)  # the assertions below hold for any init; a seed keeps the run reproducible
    head = PairHead(TINY.feat_dim, TINY.pair_hidden).eval()
    randomise_bn(head)
    return head


def test_all_pairs_equals_explicit_pairs():
    head = _head()
    feats = torch.randn(5, TINY.feat_dim)
    i, j = torch.meshgrid(torch.arange(5), torch.arange(5), indexing="ij")
    i, j = i.reshape(-1), j.reshape(-1)
    with torch.no_grad():
        grid = head.all_pairs(feats)
        flat = head(feats[i], feats[j], i == j)
    assert grid.shape == (5, 5)
    assert torch.allclose(grid.reshape(-1), flat, atol=1e-5)


def test_pair_head_sees_same_object_bit():
    head = _head()
    with torch.no_grad():
        head.first.weight[:, -1] = 3.0  # make the "same object" input matter
        feats = torch.randn(1, TINY.feat_dim).expand(4, -1)  # four identical objects
        grid = head.all_pairs(feats)
    off = grid[~torch.eye(4, dtype=torch.bool)]
    assert torch.allclose(off, off[0].expand_as(off), atol=1e-5)  # identical objects, i != j
    assert torch.allclose(grid.diagonal(), grid[0, 0].expand(4), atol=1e-5)
    assert (grid.diagonal()[0] - off[0]).abs() > 1e-3  # only the bit separates i == j from i != j


def test_pair_head_is_directed():
    head = _head()
    feats = torch.randn(3, TINY.feat_dim)
    with torch.no_grad():
        grid = head.all_pairs(feats)
    assert not torch.allclose(grid, grid.T, atol=1e-4)


def test_br_prior_net_scene_shapes():
    net = BRPriorNet(TINY).eval()
    xyz = torch.rand(6, TINY.n_points, 3) - 0.5
    with torch.no_grad():
        logits = net(xyz)
    assert logits.shape == (6, 6) and torch.isfinite(logits).all()
