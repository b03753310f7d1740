"""The fast inference path of the PointNet++ encoder (services/nets/fast.py) against the module."""

import numpy as np
import pytest
import torch

from services.nets.config import NetConfig
from services.nets.fast import FastEncoder, _max_pool
from services.nets.pointnet2 import PointNet2Encoder, build_neighbourhoods
from tests.nets._nets_data import cloud, randomise_bn

TINY = NetConfig.tiny()
# Tolerances: float32 fast path vs module differs by summation order only; bfloat16 keeps ~3
# significant digits per layer, so we ask 2% of the feature scale.
FP32_ATOL, BF16_REL = 1e-5, 2e-2


def _clouds(b: int, n: int, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    return torch.from_numpy(np.stack([cloud(k % 3, n, rng) for k in range(b)]))


@pytest.mark.parametrize("config", [TINY, NetConfig()], ids=["tiny", "paper"])
def test_fast_path_equals_reference_path(config):
    torch.manual_seed(0)
    enc = PointNet2Encoder(config).eval()
    randomise_bn(enc)
    xyz = _clouds(3 if config is TINY else 2, config.n_points)
    nbhd = build_neighbourhoods(xyz, config)
    with torch.no_grad():
        ref = enc(xyz, nbhd)
    fast32 = FastEncoder(enc, dtype=torch.float32, rows=64)(xyz, nbhd)
    fast16 = FastEncoder(enc, dtype=torch.bfloat16)(xyz, nbhd)
    assert fast32.dtype == torch.float32 and fast16.dtype == torch.float32
    assert torch.allclose(fast32, ref, atol=FP32_ATOL)
    assert (fast16 - ref).abs().max() <= BF16_REL * ref.abs().max()


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float32])
def test_max_pool_on_bits_equals_amax(dtype):
    h = torch.randn(6 * 5, 7, generator=torch.Generator().manual_seed(0)).relu().to(dtype)
    h[:5] = 0.0  # an all-zero group
    h[5:10, 0] = -0.0  # negative zeros tie with zeros
    pooled = _max_pool(h, 5)
    assert pooled.dtype == torch.float32
    assert torch.equal(pooled, h.view(6, 5, 7).amax(dim=1).float())
