"""The presets: the CPU one keeps the paper's input and structure; names and fields are checked."""

from __future__ import annotations

import pytest

from services.model.config import ModelSettings
from services.model.nets.config import DEFAULT_PRESET, NetConfig


def test_cpu_preset_keeps_the_papers_input_and_structure() -> None:
    paper, cpu, wide = NetConfig(), NetConfig.preset("cpu"), NetConfig.cpu_wide()
    assert cpu.n_points == paper.n_points == 2048 and cpu.feat_dim == paper.feat_dim == 64
    assert len(cpu.sa_npoints) == len(paper.sa_npoints) == 4 and cpu.sa_npoints[-1] == 1
    assert cpu.pair_hidden == paper.pair_hidden and cpu.sr_gcn == paper.sr_gcn  # only the encoder is resized
    assert all(
        2 * c == w for lc, lw in zip(cpu.sa_mlps, wide.sa_mlps, strict=True) for c, w in zip(lc, lw, strict=True)
    )
    assert wide.sa_npoints == cpu.sa_npoints and wide.sa_nsample == cpu.sa_nsample


def test_cpu_is_the_default_for_jobs_and_a_fresh_store() -> None:
    assert DEFAULT_PRESET == "cpu" and ModelSettings.model_fields["init_preset"].default == "cpu"


def test_presets_by_name_with_overrides_and_typos_rejected() -> None:
    assert NetConfig.preset("paper") == NetConfig()
    assert NetConfig.preset("tiny", n_points=2048).n_points == 2048
    assert NetConfig.preset("cpu", tau=0.8) == NetConfig.cpu(tau=0.8)
    with pytest.raises(ValueError, match="preset must be one of"):
        NetConfig.preset("gpu")
    with pytest.raises(ValueError, match="unknown NetConfig fields"):
        NetConfig.preset("cpu", sa_nsamples=8)
