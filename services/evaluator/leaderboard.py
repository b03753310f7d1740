"""The leaderboard of a phase: every finished submission, ranked by one column (F1 at a 20% budget by
default), as data and as a plain server-rendered HTML page (a sortable table, a small inline script, no
external asset; the script's hash is the page's whole script policy)."""

from __future__ import annotations

import base64
import hashlib
import html
from datetime import UTC, datetime

from services.common.errors import ApiError
from services.common.schemas.submissions import Leaderboard, LeaderboardEntry, Submission
from services.evaluator.phases import PhaseConfig
from services.evaluator.results import LATENCY_COLUMNS, METRICS, column, overall

TEXT_COLUMNS = ("name", "participant", "finished_at")
_LABELS = {"f1": "F1", "mcc": "MCC", "precision": "P", "recall": "R", "interactions": "interactions"}
_LATENCY_LABELS = {"step_ms_p50": "step p50 ms", "step_ms_p95": "step p95 ms"}


def metric_columns(phase: PhaseConfig) -> list[str]:
    budgets = sorted(phase.budgets, key=lambda b: (b != 0.2, -b))  # the default budget first
    return [*(column(m, b) for b in budgets for m in METRICS), *LATENCY_COLUMNS]


def _lower_first(key: str) -> bool:
    return key.startswith("interactions@") or key in LATENCY_COLUMNS or key in TEXT_COLUMNS


def default_sort(phase: PhaseConfig) -> str:
    return column("f1", 0.2 if 0.2 in phase.budgets else max(phase.budgets))


def _latency(submission: Submission) -> dict[str, float]:
    figures = submission.step_latency_ms or {}
    return {k: figures[k] for k in LATENCY_COLUMNS if k in figures}


def build(phase: PhaseConfig, submissions: list[Submission], sort: str | None, order: str | None) -> Leaderboard:
    columns = metric_columns(phase)
    sort = sort or default_sort(phase)
    if sort not in columns and sort not in TEXT_COLUMNS:
        known = ", ".join([*columns, *TEXT_COLUMNS])
        raise ApiError.for_field(422, "validation_error", "sort", f"sort by one of {known}")
    order = order or ("asc" if _lower_first(sort) else "desc")
    rows = [
        LeaderboardEntry(
            rank=0,
            submission_id=s.submission_id,
            name=s.name,
            participant=s.owner,
            mode=s.mode,
            finished_at=s.finished_at or 0.0,
            scores={**overall(s.results), **_latency(s)},
            rooms=s.results,
        )
        for s in submissions
    ]

    def key(entry: LeaderboardEntry) -> tuple:
        value: object
        if sort == "name":
            value = entry.name.lower()
        elif sort == "participant":
            value = entry.participant
        elif sort == "finished_at":
            value = entry.finished_at
        else:  # a missing figure (a client-mode submission's latency) ranks last either way
            missing = float("inf") if (order == "asc") else float("-inf")
            value = entry.scores.get(sort, missing)
        return (value,)

    rows.sort(key=lambda e: e.finished_at)  # ties: the earlier submission first (the sort is stable)
    rows.sort(key=key, reverse=order == "desc")
    for rank, entry in enumerate(rows, start=1):
        entry.rank = rank
    return Leaderboard(phase=phase.name, sort=sort, order=order, columns=columns, items=rows)  # type: ignore[arg-type]


# --- HTML ---------------------------------------------------------------------------------------
SCRIPT = """
function sortBoard(key, order) {
  var table = document.getElementById('board');
  var heads = Array.prototype.slice.call(table.tHead.rows[0].cells);
  var index = heads.findIndex(function (c) { return c.dataset.key === key; });
  if (index < 0) { return; }
  var body = table.tBodies[0];
  var rows = Array.prototype.slice.call(body.rows);
  rows.sort(function (a, b) {
    var x = a.cells[index].dataset.value, y = b.cells[index].dataset.value;
    var nx = parseFloat(x), ny = parseFloat(y);
    var c = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : x.localeCompare(y);
    return order === 'asc' ? c : -c;
  });
  rows.forEach(function (r) { body.appendChild(r); });
  table.dataset.sort = key;
  table.dataset.order = order;
  heads.forEach(function (c) { c.removeAttribute('aria-sort'); });
  heads[index].setAttribute('aria-sort', order === 'asc' ? 'ascending' : 'descending');
}
document.addEventListener('DOMContentLoaded', function () {
  var table = document.getElementById('board');
  if (!table) { return; }
  Array.prototype.forEach.call(table.tHead.rows[0].cells, function (cell) {
    var link = cell.querySelector('a');
    if (!link) { return; }
    link.addEventListener('click', function (event) {
      event.preventDefault();
      var next = (table.dataset.sort === cell.dataset.key && table.dataset.order === 'desc') ? 'asc' : 'desc';
      sortBoard(cell.dataset.key, next);
      history.replaceState(null, '', '#sort=' + encodeURIComponent(cell.dataset.key) + ':' + next);
    });
  });
  var wanted = /^#sort=([^:]+):(asc|desc)$/.exec(location.hash);
  if (wanted) { sortBoard(decodeURIComponent(wanted[1]), wanted[2]); }
});
"""

STYLE = """
body { font-family: sans-serif; margin: 2em; color: #1a1a1a; background: #fafafa; }
h1 { font-size: 1.5em; } nav a { margin-right: 1em; }
table { border-collapse: collapse; margin-top: 1em; background: #fff; }
th, td { border: 1px solid #bbb; padding: 0.35em 0.7em; text-align: right; white-space: nowrap; }
th { background: #2f4b7c; color: #fff; } th a { color: #fff; text-decoration: none; }
td.text, th.text { text-align: left; } tr:nth-child(even) td { background: #eef2f8; }
.empty { margin-top: 1em; color: #555; }
"""


def _hash(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


CONTENT_SECURITY_POLICY = f"default-src 'none'; script-src {_hash(SCRIPT)}; style-src {_hash(STYLE)}"


def _page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style><script>{SCRIPT}</script></head>"
        f"<body>{body}</body></html>\n"
    )


def _when(at: float) -> str:
    return datetime.fromtimestamp(at, UTC).strftime("%Y-%m-%d %H:%M UTC")


_TEXT_LABELS = {"name": "method", "participant": "participant", "finished_at": "finished"}


def column_label(key: str) -> str:
    """A column's heading: 'F1 @20%' for a metric column, the text columns' own words for theirs."""
    if key in _TEXT_LABELS:
        return _TEXT_LABELS[key]
    if key in _LATENCY_LABELS:
        return _LATENCY_LABELS[key]
    metric, _, budget = key.partition("@")
    return f"{_LABELS.get(metric, metric)} @{float(budget) * 100:g}%"


def render_board(board: Leaderboard, phases: list[str]) -> str:
    e = html.escape
    nav = " ".join(f'<a href="/leaderboard?phase={p}">{p}</a>' for p in phases)
    heads = [("rank", "#", False), *[(c, column_label(c), True) for c in ("name", "participant")]]
    heads += [(c, column_label(c), False) for c in board.columns]
    heads += [("finished_at", column_label("finished_at"), True)]
    cells = []
    for key, label, text in heads:
        flip = "asc" if board.sort == key and board.order == "desc" else "desc"
        link = f'<a href="/leaderboard?phase={board.phase}&amp;sort={e(key)}&amp;order={flip}">{e(label)}</a>'
        klass = ' class="text"' if text else ""
        aria = ""
        if key == board.sort:
            aria = f' aria-sort="{"ascending" if board.order == "asc" else "descending"}"'
        cells.append(f'<th data-key="{e(key)}"{klass}{aria}>{link if key != "rank" else e(label)}</th>')
    rows = []
    for entry in board.items:
        link = f'<a href="/leaderboard/{e(entry.submission_id)}">{e(entry.name)}</a>'
        tds = [
            f'<td data-value="{entry.rank}">{entry.rank}</td>',
            f'<td class="text" data-value="{e(entry.name.lower())}">{link}</td>',
            f'<td class="text" data-value="{e(entry.participant)}">{e(entry.participant)}</td>',
        ]
        for c in board.columns:
            value = entry.scores.get(c)
            shown = "-" if value is None else (f"{value:.2f}" if _lower_first(c) else f"{value:.3f}")
            tds.append(f'<td data-value="{value if value is not None else ""}">{shown}</td>')
        tds.append(f'<td class="text" data-value="{entry.finished_at}">{e(_when(entry.finished_at))}</td>')
        rows.append(f'<tr data-submission="{e(entry.submission_id)}">{"".join(tds)}</tr>')
    table = (
        f'<table id="board" data-sort="{e(board.sort)}" data-order="{board.order}"><thead><tr>{"".join(cells)}</tr>'
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )
    empty = '<p class="empty">No finished submission yet.</p>' if not board.items else ""
    body = (
        f"<h1>IFR-Explore leaderboard: {e(board.phase)} phase</h1><nav>{nav}</nav>"
        f"<p>Means over room types of the per-scene scores, and each policy server's per-step latency (its act"
        f" calls' round trips, p50 / p95); ranked by {e(column_label(board.sort))}, {board.order}."
        f" Click a column to sort; a method's name opens its per-room breakdown.</p>{table}{empty}"
    )
    return _page(f"Leaderboard ({board.phase})", body)


def render_breakdown(entry: LeaderboardEntry, phase: str) -> str:
    e = html.escape
    heads = "".join(
        f"<th{' class=text' if t else ''}>{h}</th>"
        for h, t in [
            ("room type", True),
            ("budget", False),
            ("scenes", False),
            ("P", False),
            ("R", False),
            ("F1", False),
            ("MCC", False),
            ("interactions", False),
        ]
    )
    rows = "".join(
        f'<tr><td class="text">{e(r.room_type)}</td><td>{r.budget * 100:g}%</td><td>{r.scenes}</td>'
        f"<td>{r.precision:.3f}</td><td>{r.recall:.3f}</td><td>{r.f1:.3f}</td><td>{r.mcc:.3f}</td>"
        f"<td>{r.mean_interactions:.2f}</td></tr>"
        for r in entry.rooms
    )
    body = (
        f"<h1>{e(entry.name)} <small>by {e(entry.participant)}</small></h1>"
        f'<nav><a href="/leaderboard?phase={e(phase)}">back to the {e(phase)} leaderboard</a></nav>'
        f"<p>Rank {entry.rank}, {e(entry.mode)} mode, finished {e(_when(entry.finished_at))}.</p>"
        f'<table id="rooms"><thead><tr>{heads}</tr></thead><tbody>{rows}</tbody></table>'
    )
    return _page(f"{entry.name}: per-room results", body)
