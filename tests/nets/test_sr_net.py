import pytest
import torch

from services.nets.config import NetConfig
from services.nets.edges import initial_edges, write_observed_rows
from services.nets.sr_net import SRNet

TINY = NetConfig.tiny()


def _scene(n: int = 6, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    feats = torch.randn(1, n, TINY.feat_dim, generator=g)
    centres = torch.rand(1, n, 3, generator=g) * 2
    scales = torch.rand(1, n, generator=g) + 0.2
    rb = torch.rand(1, n, n, generator=g)
    return feats, centres, scales, rb


def test_sr_net_shapes_and_batching():
    torch.manual_seed(0)
    net = SRNet(TINY).eval()
    feats, centres, scales, rb = _scene()
    edges = initial_edges(rb, centres)
    with torch.no_grad():
        one = net(feats, centres, scales, edges)
        two = net(feats.expand(2, -1, -1), centres.expand(2, -1, -1), scales.expand(2, -1), edges.expand(2, -1, -1))
    assert one.shape == (1, 6, 6) and two.shape == (2, 6, 6)
    assert torch.allclose(two[1], one[0], atol=1e-6)
    assert net.embed(feats, centres, scales, edges).shape == (1, 6, TINY.z_dim)


def test_sr_net_equivariant_to_object_order_and_translation():
    torch.manual_seed(0)
    net = SRNet(TINY).eval()
    feats, centres, scales, rb = _scene(seed=1)
    edges = initial_edges(rb, centres)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    with torch.no_grad():
        out = net(feats, centres, scales, edges)[0]
        out_p = net(feats[:, perm], centres[:, perm], scales[:, perm], edges[:, perm][:, :, perm])[0]
        moved = net(feats, centres + torch.tensor([5.0, -2.0, 1.0]), scales, edges)[0]
    assert torch.allclose(out_p, out[perm][:, perm], atol=1e-5)
    assert torch.allclose(moved, out, atol=1e-4)


def test_observed_rows_change_the_posterior():
    torch.manual_seed(0)
    net = SRNet(TINY).eval()
    feats, centres, scales, rb = _scene(seed=2)
    prior = initial_edges(rb, centres)
    mask = torch.zeros(1, 6, dtype=torch.bool)
    mask[0, 2] = True
    rows = torch.zeros(1, 6, 6)
    rows[0, 2, 4] = 1.0
    post = write_observed_rows(prior, mask, rows)
    assert torch.equal(post[0, 2], rows[0, 2]) and torch.equal(post[0, 3], prior[0, 3])
    with torch.no_grad():
        assert not torch.allclose(net(feats, centres, scales, prior), net(feats, centres, scales, post))


def test_edge_initialisations():
    rb = torch.tensor([[0.5, 0.1], [0.9, 0.0]])
    centres = torch.tensor([[0.0, 0, 0], [0.3, 0, 0]])
    far = torch.tensor([[0.0, 0, 0], [3.0, 0, 0]])
    assert torch.allclose(initial_edges(rb, centres), torch.full((2, 2), 0.6))  # all near
    assert torch.allclose(initial_edges(rb, far), torch.tensor([[0.6, 0.06], [0.54, 0.6]]))
    assert torch.allclose(initial_edges(rb, far, "prior_only", gamma=0.4), 0.4 * rb)
    assert torch.allclose(initial_edges(rb, far, "distance_only", gamma=0.8), 0.8 * torch.eye(2))
    assert torch.equal(initial_edges(rb, far, "all_ones"), torch.ones(2, 2))
    assert torch.allclose(initial_edges(rb, far, gamma=1.0), torch.tensor([[1.0, 0.1], [0.9, 1.0]]))
    with pytest.raises(ValueError):
        initial_edges(rb, far, "nonsense")
