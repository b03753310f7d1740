"""Writes every output of ``ifr reproduce`` under the results directory: the tables (Markdown + JSON),
the plots and ``reproduce.json`` (exact command, configuration, seeds, benchmark and code versions,
model versions, failures, every invocation in ``runs``). Every Markdown file opens with the provenance
block, so a table is never separated from how it was made: the code versions, benchmark versions and
presets of the cells it is computed from, and the commands that wrote here."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from services.reproduce import bar, paper, plots, tables
from services.reproduce.cells import CellRecord
from services.reproduce.methods import METHODS, OURS
from services.reproduce.provenance import UNKNOWN, RunLog, run_ids, summary
from services.reproduce.tables import markdown_table, write_json

OUTPUT_FILES = (
    "main.md",
    "main.json",
    "summary.md",
    "summary.json",
    "seeds.md",
    "seeds.json",
    "breakdown.md",
    "breakdown.json",
    "transfer.md",
    "transfer.json",
    "edge_ablation.md",
    "edge_ablation.json",
    "calibration.md",
    "calibration.json",
    "paper.md",
    "paper.json",
    "budget_rule.md",
    "budget_rule.json",
    "reproduce.json",
    "f1_vs_interactions.png",
    "touched_categories.png",
)


def provenance(meta: dict[str, Any], played: set[str]) -> str:
    """The head of every Markdown file: what the cells were made with (counted over the cells
    themselves, "unknown" for cells saved without provenance), the commands that played them (``played``:
    the run ids the cells name; a run recorded before runs had ids is listed as it may have), and the
    command that wrote the tables."""
    runs = meta["runs"]  # every invocation that wrote into this directory (provenance.RunLog)
    made = [r for r in runs if not r.get("report_only") and r.get("run_id", None) in played | {None}]
    cells = meta["cells"]

    def counted(values: dict[str, int]) -> str:
        return ", ".join(f"{name} ({n})" if name == UNKNOWN else f"`{name}` ({n})" for name, n in values.items())

    total = sum(cells["code_versions"].values())
    lines = [
        f"Provenance of the {total} cells: code {counted(cells['code_versions'])}; benchmark "
        f"{counted(cells['benchmark_versions'])}; preset {counted(cells['presets'])}",
        ("unknown: saved before cells recorded their provenance; " if UNKNOWN in cells["code_versions"] else "")
        + "each row lists its seeds and model versions in main.json, each cell its provenance in cells/",
        "Commands that played cells here: "
        + "; ".join(
            f"`{r['command']}` (code `{r.get('code_version') or 'unrecorded'}`"
            + (f", {r['outcome']})" if r.get("outcome") not in (None, "ok") else ")")
            for r in made
        ),
        f"Model versions: {meta.get('model_versions') or 'see reproduce.json'}",
    ]
    this: dict[str, Any] = next((r for r in runs if r.get("run_id") == meta.get("run_id")), {})
    if this.get("report_only"):
        lines.append(f"Tables rewritten from the saved cells by `{this['command']}` (code `{this['code_version']}`)")
    if meta.get("untrained"):
        lines.append("**Some rows use an untrained (random-init) model version: not results of the method.**")
    return "\n".join(f"> {line}  " for line in lines) + "\n\n"


def _ci(ci: list[float]) -> str:
    return f"[{ci[0]:.3f}, {ci[1]:.3f}]"


def write_main(out: Path, rows: list[dict], head: str, meta: dict) -> None:
    write_json(out / "main.json", {"provenance": meta, "rows": rows})
    body = [
        [
            r["method"],
            r["room_type"],
            r["budget"],
            r["precision"],
            r["recall"],
            r["f1"],
            _ci(r["ci_f1"]),
            r["mcc"],
            _ci(r["ci_mcc"]),
            r["mean_interactions"],
            r["scenes"],
            len(r["seeds"]),
        ]
        for r in rows
    ]
    text = "# Main table: relation graphs after test-time adaptation\n\n" + head
    text += (
        "Mean over test scenes of per-scene precision / recall / F1 / MCC over all N x N entries (observed "
        "rows included), 95% percentile bootstrap over scenes. `stop`: the uncertainty-stop mode.\n\n"
    )
    text += markdown_table(
        [
            "method",
            "room",
            "budget",
            "P",
            "R",
            "F1",
            "F1 95% CI",
            "MCC",
            "MCC 95% CI",
            "interactions",
            "scenes",
            "seeds",
        ],
        body,
    )
    (out / "main.md").write_text(text + methods_legend(rows))


def methods_legend(rows: list[dict]) -> str:
    """What each method is, and where a method ran on another's networks than its own training."""
    lines = ["\n## Methods\n"]
    for method in METHODS:
        trained = f"; networks: {method.training}" if method.training else ""
        lines.append(f"- **{method.name}**: {method.note} (picker {method.picker}, graph R > {method.tau}{trained})")
    finals = {(r["room_type"], tuple(r["model_versions"])) for r in rows if r["method"] == OURS.name}
    shared = sorted(
        {
            r["room_type"]
            for r in rows
            if r["method"] == "Abla-NoBinaryPrior" and (r["room_type"], tuple(r["model_versions"])) in finals
        }
    )
    if shared:
        lines.append(
            f"\nAbla-NoBinaryPrior in {', '.join(shared)} used Ours-Final's networks with SR edges set to 1 "
            "at test time only (no separately trained version), unlike the paper's retrained ablation."
        )
    return "\n".join(lines) + "\n"


def write_summary(out: Path, rows: list[dict], scores: bar.Scores, head: str, meta: dict) -> None:
    """Per room type, the main table at a glance and the paper's claim checked (bar.py)."""
    checks = bar.checks(scores)
    write_json(out / "summary.json", {"provenance": meta, "checks": checks})
    text = "# Summary: the main table per room type, and the paper's claim checked\n\n" + head
    text += (
        "F1 [95% interval] (MCC), mean over test scenes; `stop`: F1 (mean interactions) in the uncertainty-stop "
        "mode, where methods spend different budgets, so it is not a ranking. Full figures: `main.md`.\n\n"
    )
    text += "## F1 at a glance\n\n" + markdown_table(*bar.overview(rows)) + "\n"
    for room, body in bar.compact_rows(rows).items():
        text += f"## {room}\n\n" + markdown_table(["method", "10%", "20%", "stop (interactions)"], body) + "\n"
    text += (
        "## The paper's claim\n\nBest: the highest mean of the paper's methods (Ours-InfoGain is ours, not a "
        "rival); (within noise): the paired 95% bootstrap interval of the margin over the same test scenes holds "
        "0. Above: that interval is above 0.\n\n"
    )
    text += markdown_table(
        ["room", "budget", "claim", "verdict", "figures"],
        [[c["room_type"], c["budget"], c["claim"], c["verdict"], c["detail"]] for c in checks],
    )
    (out / "summary.md").write_text(text)


def write_seeds(out: Path, rows: list[dict], head: str, meta: dict) -> None:
    write_json(out / "seeds.json", {"provenance": meta, "rows": rows})
    body = [
        [
            r["method"],
            r["room_type"],
            r["budget"],
            ", ".join(f"{k}: {v:.3f}" for k, v in r["f1_per_seed"].items()),
            r["f1_mean"],
            r["f1_std"],
        ]
        for r in rows
    ]
    text = "# Spread over training seeds\n\n" + head + "F1 of each seed (mean over test scenes) and the sample std.\n\n"
    (out / "seeds.md").write_text(
        text + markdown_table(["method", "room", "budget", "F1 per seed", "mean", "std"], body)
    )


def write_breakdown(out: Path, rows: list[dict], head: str, meta: dict) -> None:
    write_json(out / "breakdown.json", {"provenance": meta, "rows": rows})
    kinds = [
        [
            r["method"],
            r["room_type"],
            *[
                r["kinds"].get(k, {}).get(f, float("nan"))
                for k, f in (
                    ("self", "f1"),
                    ("binary", "f1"),
                    ("self", "recall"),
                    ("binary", "recall"),
                    ("one_to_one", "recall"),
                    ("many_to_many", "recall"),
                )
            ],
        ]
        for r in rows
    ]
    geometry = [
        [
            r["method"],
            r["room_type"],
            *[
                r["geometry"].get(g, {}).get(f, float("nan"))
                for g in ("seen", "unseen")
                for f in ("precision", "recall", "f1")
            ],
            r["geometry"].get("unknown", {}).get("actual", 0),
        ]
        for r in rows
    ]
    text = "# Breakdown at the 20% budget\n\n" + head
    text += (
        "Counts pooled over test scenes. Self = diagonal entries, binary = off-diagonal (precision defined); "
        "one-to-one / many-to-many are kinds of true relations, so only their recall is defined.\n\n"
    )
    text += markdown_table(
        ["method", "room", "self F1", "binary F1", "self R", "binary R", "one-to-one R", "many-to-many R"], kinds
    )
    text += (
        "\n## Seen vs unseen geometry\n\nAn entry is unseen when either object's geometry variant was not seen "
        "in training (per-object `variant_seen` of the ground truth); benchmarks that do not say count as "
        "unknown (last column: true relations of unknown geometry).\n\n"
    )
    text += markdown_table(
        ["method", "room", "seen P", "seen R", "seen F1", "unseen P", "unseen R", "unseen F1", "unknown relations"],
        geometry,
    )
    (out / "breakdown.md").write_text(text)


def write_transfer(out: Path, rows: list[dict], head: str, meta: dict) -> None:
    write_json(out / "transfer.json", {"provenance": meta, "rows": rows})
    trains = sorted({r["train_room"] for r in rows})
    tests = sorted({r["test_set"] for r in rows}, key=lambda t: (t == "ood", t))
    cell = {(r["train_room"], r["test_set"]): f"{r['f1']:.3f} / {r['mcc']:.3f}" for r in rows}
    body = [[t, *[cell.get((t, s), "") for s in tests]] for t in trains]
    text = (
        "# Transfer: Ours-Final trained on one room type, tested on the others and on OOD (20% budget)\n\n"
        + head
        + "F1 / MCC, mean over test scenes; rows: training room type; the diagonal is the main table.\n\n"
    )
    (out / "transfer.md").write_text(text + markdown_table(["trained on \\ tested on", *tests], body))


def write_edges(out: Path, rows: list[dict], head: str, meta: dict) -> None:
    write_json(out / "edge_ablation.json", {"provenance": meta, "rows": rows})
    body = [
        [r["room_type"], r["variant"], r["prior_f1"], _ci(r["prior_ci_f1"]), r["f1"], _ci(r["ci_f1"]), r["mcc"]]
        for r in rows
    ]
    text = (
        "# GCN edge initialisation (Ours-Final's networks, 20% budget)\n\n"
        + head
        + "Edges set per request (`edge_init` of POST /v1/priors and /v1/posteriors) on Ours-Final's trained "
        "networks; the paper retrains per variant, so read these as test-time sensitivity unless the versions "
        "were trained with the same edges. Prior = R^s > 0.9 before any interaction.\n\n"
    )
    (out / "edge_ablation.md").write_text(
        text + markdown_table(["room", "edges", "prior F1", "95% CI", "F1 (20%)", "95% CI", "MCC"], body)
    )


def write_calibration(out: Path, rows: list[dict], effect: list[dict], head: str, meta: dict) -> None:
    write_json(out / "calibration.json", {"provenance": meta, "rows": rows, "temperature_effect": effect})
    body = [
        [
            r["method"],
            r["room_type"],
            r["scenes"],
            r["temperature"] or "",
            r["ece_prior"],
            r["ece_posterior"],
            r["ece_prior_all"],
            r["ece_posterior_all"],
        ]
        for r in rows
    ]
    text = (
        "# Calibration of the beliefs (20% budget)\n\n"
        + head
        + "Expected calibration error over 10 bins, over the beliefs >= 0.1 (the bins from 0.1 up: a belief "
        "that could decide an edge) and over every entry (nearly all of them in the bin [0, 0.1) of a sparse "
        "graph, so it says little): prior over every entry, posterior over the rows not observed. "
        "Ours-Final+T: temperature fitted on the scene priors of the training split's held-out validation "
        "scenes (the 10 per room type no run trains on), evaluated on every test scene; rows whose cells were "
        "made before that rule (their provenance's commit is older than the one that introduced it) were fitted "
        "on the first 20% of the test scenes by id and evaluated on the rest. Reliability diagrams: "
        "`reliability_<room>.png`.\n\n"
    )
    headers = ["method", "room", "scenes", "T", "ECE>=0.1 prior", "ECE>=0.1 posterior", "ECE all prior"]
    text += markdown_table([*headers, "ECE all posterior"], body)
    text += "\n## What temperature scaling does to the table (held-out test scenes)\n\n"
    text += markdown_table(
        [
            "room",
            "budget",
            "T",
            "scenes",
            "F1 before",
            "F1 after",
            "MCC before",
            "MCC after",
            "interactions before",
            "interactions after",
        ],
        [
            [
                e["room_type"],
                e["budget"],
                e["temperature"],
                e["scenes"],
                e["f1_before"],
                e["f1_after"],
                e["mcc_before"],
                e["mcc_after"],
                e["interactions_before"],
                e["interactions_after"],
            ]
            for e in effect
        ],
    )
    (out / "calibration.md").write_text(text)


def write_paper(out: Path, main_rows: list[dict], scores: bar.Scores, head: str, meta: dict) -> None:
    rows, checks = paper.side_by_side(main_rows), paper.claim_checks(scores)
    sentences = paper.claim_sentences(checks)
    write_json(out / "paper.json", {"provenance": meta, "rows": rows, "claims": checks, "sentences": sentences})

    def ours(r: dict) -> str:
        if r["f1"] is None:
            return "not played"
        return f"{r['f1']:.3f} [{r['ci_f1'][0]:.3f}, {r['ci_f1'][1]:.3f}] ({r['mcc']:.3f})"

    body = [
        [
            r["room_type"],
            r["budget"],
            f"**{r['method']}**" if r["method"] == OURS.name else r["method"],
            f"{r['paper_f1']:.3f} ({r['paper_mcc']:.3f})",
            ours(r),
            "" if r["f1_minus_paper"] is None else f"{r['f1_minus_paper']:+.3f}",
            ",".join(str(s) for s in r["seeds"]),
        ]
        for r in rows
    ]

    def margin(c: dict) -> list[str]:
        return (
            ["", ""]
            if c["verdict"] == "missing"
            else [f"{c['margin']:+.3f}", f"[{c['ci'][0]:+.3f}, {c['ci'][1]:+.3f}]"]
        )

    claims = [[c["claim"], c["room_type"], c["budget"], c["verdict"], *margin(c)] for c in checks]
    text = (
        "# The paper's table beside ours\n\n"
        + head
        + "The paper's Table 1 (F1, MCC) beside ours: F1 [95% interval over test scenes] (MCC), ours minus the "
        "paper's F1, the training seeds of our row. Then each claim of the paper's results section, checked per "
        "room type and budget with the paired 95% bootstrap interval of the F1 margin over the scenes both "
        "methods played: holds (interval above 0), does not hold (below 0), within noise (spans 0); where the two "
        "rows have different seeds, each scene's score is first averaged over the seeds of its row.\n\n"
        "## The claims\n\n" + "".join(f"- {s}\n" for s in sentences) + "\n## Cell by cell\n\n"
    )
    headers = ["room", "budget", "method", "paper F1 (MCC)", "ours F1 [95%] (MCC)", "ours - paper", "seeds"]
    text += markdown_table(headers, body)
    text += "\n## Every claim in every cell\n\n"
    text += markdown_table(["claim", "room", "budget", "verdict", "F1 margin", "paired 95%"], claims)
    (out / "paper.md").write_text(text)


def write_budget_rule(out: Path, rows: list[dict], head: str, meta: dict) -> None:
    write_json(out / "budget_rule.json", {"provenance": meta, "rows": rows})
    by = {(r["rule"], r["room_type"], r["budget"]): r for r in rows}

    def cell(rule: str, room: str, budget: str) -> str:
        r = by.get((rule, room, budget))
        return (
            ""
            if r is None
            else f"{r['f1']:.3f} [{r['ci_f1'][0]:.3f}, {r['ci_f1'][1]:.3f}] ({r['mean_interactions']:.1f})"
        )

    body = [
        [
            room,
            budget,
            f"{paper.PAPER['Random'][budget][room][2]:.3f}",
            cell("floor", room, budget),
            cell("release", room, budget),
        ]
        for room in paper.ROOMS
        for budget in bar.BUDGETS
        if any((rule, room, budget) in by for rule in ("floor", "release"))
    ]
    text = (
        "# Random under the two budget rules\n\n"
        + head
        + "F1 [95% interval over test scenes] (mean interactions) of Random, seed 0: under this system's rule, "
        "`max(1, floor(p N))` (the main table's Random), and under the paper's release's, `int((N + 1) p) + 1` "
        "(docs/reference.md, Budget rule), beside the paper's Random.\n\n"
    )
    headers = ["room", "budget", "paper", "floor(p N) (ours)", "int((N + 1) p) + 1 (release)"]
    (out / "budget_rule.md").write_text(text + markdown_table(headers, body))


def write_all(out: Path, records: list[CellRecord], meta: dict[str, Any], resamples: int) -> list[Path]:
    """Every table and plot from the finished cells; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    meta = {**meta, "untrained": any(r.trained is False for r in records)}
    meta["model_versions"] = sorted({r.model_version for r in records if r.model_version})
    meta["cells"] = summary(r.provenance for r in records)
    meta = RunLog(out).write_report(meta)  # with every run on disk, concurrent ones included
    head = provenance(meta, run_ids(r.provenance for r in records))
    main = tables.main_rows(records, resamples)
    write_main(out, main, head, meta)
    scores = tables.main_scores(records)
    write_summary(out, main, scores, head, meta)
    write_paper(out, main, scores, head, meta)
    write_budget_rule(out, tables.budget_rule_rows(records, resamples), head, meta)
    write_seeds(out, tables.seed_rows(records), head, meta)
    write_breakdown(out, tables.breakdown_rows(records), head, meta)
    write_transfer(out, tables.transfer_rows(records, resamples), head, meta)
    write_edges(out, tables.edge_rows(records, resamples), head, meta)
    calibration = tables.calibration_rows(records, resamples)
    write_calibration(out, calibration, tables.calibration_effect_rows(records, resamples), head, meta)
    written = [out / name for name in OUTPUT_FILES if not name.endswith(".png")]
    written += plots.write_plots(out, records, calibration)
    return written
