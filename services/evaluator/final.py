"""The final phase (BEHAVIOR's rule): the best policy servers of the public test board are re-run, by the
organisers, on hidden scenes no test submission ever played (``phases.py``: the same seed's later
scenes), and ranked on a board of their own. Nobody submits to it.

A finalist is a participant's best finished test-phase submission in policy-server mode (a client-mode
one cannot be re-run: its player is the participant's own code), ranked as the test board ranks; the top
K participants go on. Each re-run is a new submission of the final phase, in its owner's name, with the
same policy URL and encoding, not counted against any quota; its id is derived from the test
submission's, so running the final again neither duplicates nor re-plays one.
"""

from __future__ import annotations

from services.common.schemas.submissions import Leaderboard, Submission, Task
from services.evaluator.records import new_submission_id, utc_day


def finalists(board: Leaderboard, finished: dict[str, Submission], top_k: int) -> list[Submission]:
    """The top ``top_k`` participants' best re-runnable test submissions, in board order."""
    chosen: list[Submission] = []
    seen: set[str] = set()
    for entry in board.items:
        submission = finished.get(entry.submission_id)
        if submission is None or submission.mode != "policy_server" or submission.owner in seen:
            continue
        seen.add(submission.owner)
        chosen.append(submission)
        if len(chosen) == top_k:
            break
    return chosen


def final_submission(test: Submission, tasks: list[Task], now: float) -> Submission:
    return Submission(
        submission_id=new_submission_id(test.owner, f"final-of-{test.submission_id}"),
        owner=test.owner,
        name=test.name,
        phase="final",
        mode="policy_server",
        policy_url=test.policy_url,
        policy_info=test.policy_info,
        encoding=test.encoding,
        status="submitted",
        created_at=now,
        tasks_total=len(tasks),
        tasks=tasks,
        quota_day=utc_day(now),
    )
