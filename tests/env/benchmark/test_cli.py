"""The `ifr data` sub-app, driven through typer's test runner."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from services.cli.data import app
from services.env.benchmark.store import BenchmarkStore

runner = CliRunner()


def test_stats_json_keys(tmp_path: Path) -> None:
    res = runner.invoke(app, ["stats", "--json", "--layout-only", "--sample", "2", "--data-dir", str(tmp_path)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for group in ("kitchen", "bathroom", "bedroom", "living_room", "ood"):
        assert set(out[group]) == {
            "scenes",
            "objects_per_scene",
            "interactive_per_scene",
            "relations_per_scene",
            "categories",
        }
    for key in (
        "relation_types",
        "one_to_one_types",
        "many_to_many_types",
        "self_types",
        "categories_total",
        "geometry_variants",
        "share_relations_within_0_5m",
    ):
        assert key in out
    for room_type in ("kitchen", "bathroom", "bedroom", "living_room"):
        assert set(out["test_split"][room_type]) == {
            "test_scenes",
            "unseen_variant_share",
            "one_to_one_share",
            "many_to_many_share",
            "self_share",
            "category_oracle_f1",
            "interaction_oracle_f1",
            "scenes_without_relation",
        }
        assert out["test_split"][room_type]["scenes_without_relation"] == 0
    assert set(out["leaks"]) >= {"switch_vs_outlet_height_balanced_accuracy", "variant_from_scale_accuracy"}


def test_stats_on_a_missing_cache_says_it_builds_it(tmp_path: Path) -> None:
    res = runner.invoke(app, ["stats", "--sample", "1", "--workers", "1", "--data-dir", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "building 12 missing scenes" in res.output and "cat-oracle F1" in res.output
    assert len(BenchmarkStore(tmp_path).missing([s.scene_id for s in BenchmarkStore(tmp_path).list_scenes()])) == 1248


def test_stats_table_shows_the_paper(tmp_path: Path) -> None:
    res = runner.invoke(app, ["stats", "--layout-only", "--sample", "1", "--data-dir", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "69.6" in res.output and "ours / paper" in res.output


def test_render_and_gallery(store: BenchmarkStore, tmp_path: Path) -> None:
    out = tmp_path / "scene.png"
    res = runner.invoke(app, ["render", "kitchen-train-0000", "-o", str(out), "--data-dir", str(store.data_dir)])
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:4] == b"\x89PNG"
    gal = tmp_path / "gallery.png"
    res = runner.invoke(app, ["gallery", "Knife", "-o", str(gal), "--data-dir", str(store.data_dir)])
    assert res.exit_code == 0, res.output
    assert gal.stat().st_size > 10_000


def test_bad_arguments_fail_cleanly(tmp_path: Path) -> None:
    assert runner.invoke(app, ["render", "garage-train-0000", "--data-dir", str(tmp_path)]).exit_code != 0
    assert runner.invoke(app, ["generate", "--room-type", "garage", "--data-dir", str(tmp_path)]).exit_code != 0
    assert runner.invoke(app, ["gallery", "Unicorn", "--data-dir", str(tmp_path)]).exit_code != 0
