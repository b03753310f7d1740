"""The model service's predictor over a bundle (numpy in, numpy out) and the bundle's on-disk format."""

import numpy as np
import pytest
import torch

from services.model.bundle import ModelBundle, load_bundle, save_bundle
from services.model.predictor import Predictor
from services.nets.config import NetConfig
from tests.nets._nets_data import cloud, randomise_bn

TINY = NetConfig.tiny()


def _scene(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    points = np.stack([cloud(k % 3, TINY.n_points, rng) for k in range(n)])
    return points, rng.uniform(0, 3, (n, 3)).astype(np.float32), rng.uniform(0.2, 1, n).astype(np.float32)


def test_predictor_contract_and_observed_rows():
    pred = Predictor(ModelBundle.random_init(TINY, seed=1), precision="float32")
    points, centres, scales = _scene(7)
    feats = pred.encode(points)
    assert feats.shape == (7, TINY.feat_dim) and feats.dtype == np.float32
    rb = pred.binary_prior(feats)
    assert rb.shape == (7, 7) and ((rb >= 0) & (rb <= 1)).all()
    rs = pred.scene_prior(feats, centres, scales, rb)
    assert rs.shape == (7, 7) and rs.dtype == np.float32
    row = np.zeros(7, dtype=bool)
    row[4] = True
    post = pred.posterior(feats, centres, scales, rb, {2: row})
    assert np.array_equal(post[2], row.astype(np.float32))
    assert np.allclose(pred.posterior(feats, centres, scales, rb, {}), rs, atol=1e-6)


def test_predictor_rejects_bad_input():
    pred = Predictor(ModelBundle.random_init(TINY), precision="float32")
    points, centres, scales = _scene(3)
    with pytest.raises(ValueError, match="points"):
        pred.encode(points[:, :10])
    bad = points.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        pred.encode(bad)
    feats = pred.encode(points)
    rb = pred.binary_prior(feats)
    with pytest.raises(ValueError, match="out of range"):
        pred.posterior(feats, centres, scales, rb, {5: np.zeros(3)})
    with pytest.raises(ValueError, match="centres"):
        pred.scene_prior(feats, centres[:2], scales, rb)
    with pytest.raises(ValueError, match="precision"):
        Predictor(ModelBundle.random_init(TINY), precision="float8")
    mixed = Predictor(ModelBundle.random_init(TINY), precision="mixed")
    assert [lv.dtype for lv in mixed.fast_encoder.levels] == [torch.float32] * 2 + [torch.bfloat16] * 2


def test_bundle_roundtrip_is_exact_and_safe(tmp_path):
    bundle = ModelBundle.random_init(TINY, seed=3)
    randomise_bn(bundle.br)
    bundle.version, bundle.trained = "v0007", True
    save_bundle(bundle, tmp_path / "v0007")
    save_bundle(bundle, tmp_path / "v0007")  # overwriting an existing version is atomic too
    assert sorted(p.name for p in (tmp_path / "v0007").iterdir()) == ["config.json", "meta.json", "weights.safetensors"]
    assert [p.name for p in tmp_path.iterdir()] == ["v0007"]  # no temp dirs left behind
    loaded = load_bundle(tmp_path / "v0007")
    assert loaded.config == TINY and loaded.version == "v0007" and loaded.trained
    points, centres, scales = _scene(4)
    a, b = Predictor(bundle, precision="float32"), Predictor(loaded, precision="float32")
    fa, fb = a.encode(points), b.encode(points)
    assert np.array_equal(fa, fb)
    rb = a.binary_prior(fa)
    assert np.array_equal(a.scene_prior(fa, centres, scales, rb), b.scene_prior(fb, centres, scales, rb))
    assert ModelBundle.random_init(TINY).version == "random-init"
    assert not ModelBundle.random_init(TINY).trained


def test_neighbourhood_cache_is_shared_and_exact():
    from services.model.predictor import NeighbourhoodCache

    cache = NeighbourhoodCache(max_objects=5)
    bundle = ModelBundle.random_init(TINY)
    cached = Predictor(bundle, precision="float32", neighbourhoods=cache)
    plain = Predictor(bundle, precision="float32", neighbourhoods=None)
    points, _, _ = _scene(4)
    first = cached.encode(points)
    assert (cache.hits, cache.misses) == (0, 4)
    other_version = Predictor(ModelBundle.random_init(TINY, seed=9), precision="float32", neighbourhoods=cache)
    other_version.encode(points[::-1].copy())  # same clouds, another order, another model
    assert (cache.hits, cache.misses) == (4, 4)
    assert np.array_equal(cached.encode(points), first)
    assert np.allclose(plain.encode(points), first, atol=1e-6)
    cached.encode(_scene(3, seed=5)[0])
    assert len(cache._lru) == 5  # least recently used evicted


def test_sharded_encoding_equals_one_call_and_keeps_thread_settings():
    from concurrent.futures import ThreadPoolExecutor

    before = torch.get_num_threads()
    bundle = ModelBundle.random_init(TINY, seed=2)
    points, _, _ = _scene(5)
    one = Predictor(bundle, threads=1, precision="float32", neighbourhoods=None).encode(points)
    torch.set_num_threads(before)
    sharded = Predictor(bundle, threads=2, precision="float32", neighbourhoods=None)
    assert sharded.shards is not None and sharded.shards.n == 2
    assert np.allclose(sharded.encode(points), one, atol=1e-6)
    assert torch.get_num_threads() == 2  # threads=2 was asked for this thread
    with ThreadPoolExecutor(1) as fresh:  # threads created later keep the process default
        assert fresh.submit(torch.get_num_threads).result() == 2
    assert sharded.shards.pool.submit(torch.get_num_threads).result() == 1
    torch.set_num_threads(before)
