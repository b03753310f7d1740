import math

import torch

from services.nets.gcn import GCNLayer, gcn_norm

# 4-node graph, weights[j, i] = w_ji (edge j -> i): 0 -> 1 (1.0), 1 -> 2 (0.5), 3 -> 0 (1.0).
W = torch.tensor(
    [
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.5, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
    ]
)


def test_gcn_norm_matches_hand_computation():
    # d_i = 1 + sum_j w_ji: d0 = 1 + w30 = 2, d1 = 1 + w01 = 2, d2 = 1 + w12 = 1.5, d3 = 1.
    # P[i, j] = (w_ji + [i == j]) / sqrt(d_j d_i).
    expected = torch.tensor(
        [
            [1 / 2, 0.0, 0.0, 1 / math.sqrt(2 * 1)],
            [1 / math.sqrt(2 * 2), 1 / 2, 0.0, 0.0],
            [0.0, 0.5 / math.sqrt(2 * 1.5), 1 / 1.5, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    assert torch.allclose(gcn_norm(W), expected, atol=1e-6)


def test_gcn_layer_matches_hand_computation():
    layer = GCNLayer(2, 1, bias=False)
    with torch.no_grad():
        layer.theta.weight.copy_(torch.tensor([[1.0, -2.0]]))  # Theta n = n[0] - 2 n[1]
    n = torch.tensor([[1.0, 0.0], [0.0, 1.0], [2.0, 1.0], [3.0, 0.0]])
    theta_n = torch.tensor([1.0, -2.0, 0.0, 3.0])
    expected = torch.tensor(
        [
            0.5 * theta_n[0] + theta_n[3] / math.sqrt(2),  # node 0 hears itself and node 3
            theta_n[0] / 2 + 0.5 * theta_n[1],  # node 1 hears node 0
            0.5 / math.sqrt(3) * theta_n[1] + theta_n[2] / 1.5,  # node 2 hears node 1 (w = 0.5)
            theta_n[3],  # node 3 has no incoming edge
        ]
    )[:, None]
    out = layer(n[None], W[None])
    assert out.size() == (1, 4, 1)
    assert torch.allclose(out[0], expected, atol=1e-6)


def test_gcn_batched_and_without_self_loops():
    torch.manual_seed(0)
    layer = GCNLayer(3, 5)
    x, w = torch.randn(2, 6, 3), torch.rand(2, 6, 6)
    out = layer(x, w)
    assert out.shape == (2, 6, 5)
    assert torch.allclose(out[1], layer(x[1:], w[1:])[0], atol=1e-6)
    p = gcn_norm(W, add_self_loops=False)
    # without self loops node 2 has d = 0.5 and hears node 1 with 0.5 / sqrt(d1 d2), d1 = 1.
    assert math.isclose(p[2, 1].item(), 0.5 / math.sqrt(1 * 0.5), rel_tol=1e-6)
    assert p[2, 2].item() == 0.0
