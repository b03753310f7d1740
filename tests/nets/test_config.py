"""The presets: the CPU one keeps the paper's input and structure; names and fields are checked."""

from __future__ import annotations

import pytest

from services.nets.config import NetConfig


def test_cpu_preset_keeps_the_papers_input_and_structure() -> None:
    paper, cpu, wide = NetConfig(), NetConfig.preset("cpu"), NetConfig.cpu_wide()
    assert cpu.n_points == paper.n_points == 2048 and cpu.feat_dim == paper.feat_dim == 64
    assert len(cpu.sa_npoints) == len(paper.sa_npoints) == 4 and cpu.sa_npoints[-1] == 1
    assert cpu.pair_hidden == paper.pair_hidden and cpu.sr_gcn == paper.sr_gcn  # only the encoder is resized
    assert all(
        2 * c == w for lc, lw in zip(cpu.sa_mlps, wide.sa_mlps, strict=True) for c, w in zip(lc, lw, strict=True)
    )
    assert wide.sa_npoints == cpu.sa_npoints and wide.sa_nsample == cpu.sa_nsample


def test_presets_by_name_with_overrides_and_typos_rejected() -> None:
    assert NetConfig.preset("paper") == NetConfig()
    assert NetConfig.preset("tiny", n_points=2048).n_points == 2048
    assert NetConfig.preset("cpu", tau=0.8) == NetConfig.cpu(tau=0.8)
    with pytest.raises(ValueError, match="preset must be one of"):
        NetConfig.preset("gpu")
    with pytest.raises(ValueError, match="unknown NetConfig fields"):
        NetConfig.preset("cpu", sa_nsamples=8)


def test_cpu_heads_are_leaky_and_old_bundles_load_as_trained() -> None:
    assert NetConfig.cpu().head_activation == "leaky_relu" and NetConfig().head_activation == "relu"
    old = NetConfig.cpu().to_dict()
    del old["head_activation"]  # a config.json written before the field existed
    assert NetConfig.from_dict(old).head_activation == "relu"
    with pytest.raises(ValueError, match="head_activation must be one of"):
        NetConfig.cpu(head_activation="gelu")


@pytest.mark.parametrize(("activation", "learns"), [("relu", False), ("leaky_relu", True)])
def test_a_pair_with_every_unit_off_still_gets_gradient_only_when_leaky(activation: str, learns: bool) -> None:
    """The first shipped model's defect: its likeliest pairs had every unit feeding the output off,
    so they sat at sigmoid(bias) with no gradient to move them (R^b capped at 0.309)."""
    import torch

    from services.nets.br_prior import PairHead

    head = PairHead(feat_dim=3, hidden=(4,), activation=activation).eval()
    with torch.no_grad():
        head.first.weight.fill_(-1.0)  # every unit off for non-negative features
    f = torch.ones(1, 3, requires_grad=True)
    logit = head(f, f, torch.tensor([False]))
    logit.sum().backward()
    assert f.grad is not None
    assert bool(f.grad.abs().sum() > 0) is learns
