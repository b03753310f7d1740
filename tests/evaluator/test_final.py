"""The final phase on the real stack: nobody submits to it; an admin re-runs the test board's top K
participants there, on hidden scenes no test submission played, and they are ranked on its own board."""

from __future__ import annotations

import json

import pytest
import redis

from services.common.errors import ApiError
from services.common.hidden_scenes import hidden_scene_id
from services.common.schemas.submissions import SubmissionCreate
from services.evaluator.records import _key as record_key
from tests.evaluator.conftest import BUDGETS, FINAL_SCENES_PER_ROOM, ROOM_TYPES, SCENES_PER_ROOM, wait_ended


def test_the_final_phase_reruns_the_test_boards_best_on_scenes_never_seen(
    eval_stack, random_policy, reference_policy
) -> None:  # noqa: ANN001
    participant = eval_stack.client(eval_stack.token("finalist-ref"))
    other = eval_stack.client(eval_stack.token("finalist-rand"))
    mine = participant.submit(
        SubmissionCreate(phase="test", mode="policy_server", name="Ours-final", policy_url=reference_policy.url)
    ).submission_id
    theirs = other.submit(
        SubmissionCreate(phase="test", mode="policy_server", name="Random-final", policy_url=random_policy.url)
    ).submission_id
    for client, sid in ((participant, mine), (other, theirs)):
        assert wait_ended(client, sid, timeout=240).status == "finished"

    with pytest.raises(ApiError) as refused:  # by invitation only
        participant.submit(
            SubmissionCreate(phase="final", mode="policy_server", name="sneak", policy_url=reference_policy.url)
        )
    assert (refused.value.status, refused.value.code) == (403, "final_by_invitation")
    admin = eval_stack.client(eval_stack.token("organiser", scope="admin"))
    with pytest.raises(ApiError) as not_admin:
        participant.run_final(2)
    assert not_admin.value.status == 403

    board = admin.leaderboard("test")
    expected, owners = [], set()
    for entry in board.items:  # the first two participants, each by its best policy-server submission
        if entry.mode == "policy_server" and entry.participant not in owners:
            owners.add(entry.participant)
            expected.append(entry)
    expected = expected[:2]
    ran = admin.run_final(2)
    assert [(s.owner, s.name, s.phase) for s in ran.items] == [(e.participant, e.name, "final") for e in expected]
    again = admin.run_final(2)
    assert [s.submission_id for s in again.items] == [s.submission_id for s in ran.items]  # idempotent

    # its scenes: the hidden seed's next ones, none of which the test phase plays
    seed = int(eval_stack.hidden_seed)
    rooms = ROOM_TYPES.split(",")
    test_ids = {hidden_scene_id(seed, rt, i) for rt in rooms for i in range(SCENES_PER_ROOM)}
    final_ids = {
        hidden_scene_id(seed, rt, i)
        for rt in rooms
        for i in range(SCENES_PER_ROOM, SCENES_PER_ROOM + FINAL_SCENES_PER_ROOM)
    }
    with redis.Redis.from_url(eval_stack.redis_url) as r:
        stored = json.loads(r.get(record_key(ran.items[0].submission_id)))
    assert {t["scene_id"] for t in stored["tasks"]} == final_ids and not final_ids & test_ids
    assert len(stored["tasks"]) == len(final_ids) * len(BUDGETS)

    ended = [wait_ended(admin, s.submission_id, timeout=240) for s in ran.items]
    finished = {s.submission_id for s in ended if s.status == "finished"}
    assert finished, [s.failure for s in ended]
    final_board = admin.leaderboard("final")
    assert {e.submission_id for e in final_board.items} >= finished
    assert {e.participant for e in final_board.items} <= {e.participant for e in expected}
