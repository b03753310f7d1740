"""The leaderboard: JSON ranking, and the HTML page the evaluator serves, rendered by headless
Chromium (Debian's package): a screenshot that shows the table, the page's own script sorting the
table from the URL, the server's sort, each entry's per-room page."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

from services.common.schemas.submissions import SubmissionCreate
from services.policies.random import RandomPolicy
from tests.evaluator.client_play import play_submission

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")
HEADER_RGB = (0x2F, 0x4B, 0x7C)  # the table header's background (leaderboard.STYLE)


@pytest.fixture(scope="module")
def board(eval_stack) -> list[str]:  # noqa: ANN001
    """Three finished dev submissions with different scores: the ids."""
    ids = []
    for name, policy in (("alpha-empty", None), ("zeta-random", RandomPolicy(0)), ("mu-random", RandomPolicy(7))):
        client = eval_stack.client(eval_stack.token(f"board-{name}"))
        submission = client.submit(SubmissionCreate(phase="dev", mode="client", name=name))
        if policy is None:
            for task in range(submission.tasks_total):
                client.open_task(submission.submission_id, task)
                client.predict(submission.submission_id, task, [])
        else:
            play_submission(policy, eval_stack.env.url, client, submission)
        assert client.submission(submission.submission_id).status == "finished"
        ids.append(submission.submission_id)
    return ids


def _rows(page: str) -> list[tuple[str, str]]:
    """(submission id, method name) of the table's rows, in document order."""
    return re.findall(r'<tr data-submission="([^"]+)">.*?<a href="/leaderboard/[^"]+">([^<]+)</a>', page)


def _chromium(*args: str) -> subprocess.CompletedProcess:
    assert CHROMIUM is not None
    return subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--virtual-time-budget=3000",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=90,
        check=True,
    )


def test_json_ranks_by_f1_at_20_percent_and_sorts_on_request(eval_stack, board) -> None:
    client = eval_stack.client(eval_stack.token())
    ranked = client.leaderboard("dev")
    assert ranked.sort == "f1@0.2" and ranked.order == "desc"
    f1 = [e.scores["f1@0.2"] for e in ranked.items]
    assert f1 == sorted(f1, reverse=True) and [e.rank for e in ranked.items] == list(range(1, len(f1) + 1))
    ours = {e.submission_id: e for e in ranked.items if e.submission_id in board}
    assert ours[board[0]].scores["f1@0.2"] == 0.0 < ours[board[1]].scores["f1@0.2"]
    assert {r.room_type for r in ours[board[1]].rooms} == {"bathroom", "bedroom"}
    by_name = client.leaderboard("dev", sort="name", order="asc")
    assert [e.name.lower() for e in by_name.items] == sorted(e.name.lower() for e in by_name.items)
    bad = httpx.get(f"{eval_stack.evaluator.url}/v1/leaderboard", params={"phase": "dev", "sort": "secret"})
    assert bad.status_code == 422


def test_the_page_links_each_entry_to_its_per_room_breakdown(eval_stack, board) -> None:
    url = eval_stack.evaluator.url
    page = httpx.get(f"{url}/leaderboard", params={"phase": "dev"})
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "script-src 'sha256-" in page.headers["content-security-policy"]  # only its own inline script
    assert "http" not in page.text.split("<body>")[0]  # no external asset
    rows = _rows(page.text)
    assert {sid for sid, _ in rows} >= set(board)
    breakdown = httpx.get(f"{url}/leaderboard/{board[1]}")
    assert breakdown.status_code == 200
    assert "bathroom" in breakdown.text and "bedroom" in breakdown.text and "zeta-random" in breakdown.text
    for column in ("name", "participant", "finished_at"):  # the text columns' headings too (once a 500)
        by_column = httpx.get(f"{url}/leaderboard", params={"phase": "dev", "sort": column, "order": "asc"})
        assert by_column.status_code == 200, by_column.text
        assert len(_rows(by_column.text)) == len(rows)
        if column == "name":
            names = [name.lower() for _, name in _rows(by_column.text)]
            assert names == sorted(names)
    assert httpx.get(f"{url}/leaderboard/sub-unknown").status_code == 404


@needs_chromium
def test_headless_chromium_renders_the_table(eval_stack, board, tmp_path: Path) -> None:
    shot = tmp_path / "leaderboard.png"
    _chromium(f"--screenshot={shot}", "--window-size=1400,900", f"{eval_stack.evaluator.url}/leaderboard?phase=dev")
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert image.shape[:2] == (900, 1400)
    assert image.std() > 20  # not a blank page
    header = np.abs(image - np.array(HEADER_RGB)).sum(axis=2) < 30
    rows, cols = np.nonzero(header)
    assert header.sum() > 5000, "the table's header row is not on the screenshot"
    # below the header, the table body: text on the rows' light backgrounds
    body = image[rows.max() + 2 : rows.max() + 80, cols.min() : cols.max()]
    assert body.size and body.std() > 15 and (body.sum(axis=2) < 200).sum() > 200  # dark text pixels


@needs_chromium
def test_the_pages_script_sorts_the_table_from_the_url(eval_stack, board) -> None:
    url = f"{eval_stack.evaluator.url}/leaderboard?phase=dev"
    served = [name.lower() for _, name in _rows(httpx.get(url).text)]
    for hash_, key in (("#sort=name:asc", lambda names: sorted(names)), ("#sort=name:desc", None)):
        dom = _chromium("--dump-dom", url + hash_).stdout
        names = [name.lower() for _, name in _rows(dom)]
        assert sorted(names) == sorted(served) and len(names) >= 3
        expected = sorted(served) if key else sorted(served, reverse=True)
        assert names == expected, (hash_, names)
        assert 'aria-sort="' in dom
    assert served != sorted(served)  # the server's order (by F1) is not the name order: the script sorted
