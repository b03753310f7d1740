"""Client-driven submissions: the participant plays each task itself. The evaluator opens the task's
env episode on the participant's behalf (the phase's budget, one episode per task: a participant
cannot open episodes on hidden scenes itself, so it cannot spend several budgets on one), the
participant interacts with it using its own token, then posts the predicted graph; the server scores it.
"""

from __future__ import annotations

import time

import numpy as np

from services.common.clients.env import AsyncEnvClient
from services.common.errors import ApiError
from services.common.schemas.episodes import Episode
from services.common.schemas.submissions import Failure, PredictionAccepted, Submission, Task
from services.evaluator.play import graph_from_edges, score_task
from services.evaluator.records import SubmissionStore, is_terminal
from services.evaluator.results import room_scores


def _task(submission: Submission, task: int) -> Task:
    if submission.mode != "client":
        raise ApiError(409, "not_client_mode", "this submission is evaluated by the server (policy_server mode)")
    if not 0 <= task < len(submission.tasks):
        raise ApiError.for_field(404, "task_not_found", "task", f"no task {task} (0..{len(submission.tasks) - 1})")
    return submission.tasks[task]


async def _check_open(store: SubmissionStore, submission: Submission) -> None:
    if is_terminal(submission):
        raise ApiError(409, "submission_ended", f"submission {submission.submission_id} is {submission.status}")
    if submission.deadline_at is not None and time.time() > submission.deadline_at:
        submission.status = "failed"
        submission.failure = Failure(category="timeout", message="not every prediction was posted before the deadline")
        submission.finished_at = time.time()
        await store.save(submission)
        raise ApiError(409, "submission_ended", "the submission's deadline has passed")


async def open_episode(store: SubmissionStore, env: AsyncEnvClient, submission: Submission, task: int) -> Episode:
    """The task's episode, opened on first call (idempotent: the same episode afterwards)."""
    entry = _task(submission, task)
    await _check_open(store, submission)
    if entry.done:
        raise ApiError(409, "task_done", f"task {task} already has its prediction")
    if entry.episode_id is not None:
        return await env.get_episode(entry.episode_id)
    episode = await env.create_episode(entry.scene_id, budget_fraction=entry.budget_fraction, owner=submission.owner)
    winner = await store.set_episode(submission.submission_id, task, episode.episode_id)
    if winner != episode.episode_id:  # a concurrent request opened one first: one episode per task
        await env.close_episode(episode.episode_id)
        return await env.get_episode(winner)
    entry.episode_id = winner
    if submission.status == "submitted":
        submission.status, submission.started_at = "running", time.time()
    await store.save(submission)
    return episode


async def predict(
    store: SubmissionStore,
    env: AsyncEnvClient,
    submission: Submission,
    task: int,
    edges: list[list[int]],
    truth: np.ndarray,
) -> PredictionAccepted:
    entry = _task(submission, task)
    await _check_open(store, submission)
    if entry.episode_id is None:
        raise ApiError(409, "episode_not_opened", f"open task {task}'s episode first (POST .../tasks/{task}/episode)")
    if entry.done:
        raise ApiError(409, "task_done", f"task {task} already has its prediction")
    n = int(truth.shape[0])
    graph = graph_from_edges(edges, n)
    if isinstance(graph, str):
        raise ApiError.for_field(422, "invalid_edges", "edges", graph)
    await env.close_episode(entry.episode_id)  # no interaction after the prediction
    history = await env.get_episode(entry.episode_id)
    result = score_task(entry, graph, truth, len(history.interactions), 0, "client", 0.0)
    if not await store.commit_task(submission.submission_id, result):
        raise ApiError(409, "task_done", f"task {task} already has its prediction")
    done = await store.task_results(submission.submission_id)
    submission.tasks_done = len(done)
    if len(done) == len(submission.tasks):
        submission.results = room_scores(done[t.task] for t in submission.tasks)
        submission.status, submission.finished_at = "finished", time.time()
    await store.save(submission)
    return PredictionAccepted(
        submission_id=submission.submission_id,
        task=task,
        tasks_left=len(submission.tasks) - len(done),
        status=submission.status,
    )
