"""The policy-server protocol over a websocket: the shipped policies submitted as ``ws://`` URLs are
evaluated and ranked end to end (random gets exactly its HTTP scores), and every wrong answer a
websocket can give is the policy's fault (a real misbehaving server process, one path per way)."""

from __future__ import annotations

import asyncio
import os
import sys
from collections.abc import Iterator

import numpy as np
import pytest

from services.common.schemas.models import InlineScene
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyObservation, PolicyPrediction
from services.common.schemas.submissions import SubmissionCreate
from services.evaluator.addresses import AllowedAddresses
from services.evaluator.policy_client import Malformed, PolicyTimeout, PolicyUnreachable, policy_client
from services.stack.processes import spawn, stop
from services.stack.redis_server import free_port
from tests.evaluator.conftest import TASKS, wait_ended, wait_http


def _ws(http_url: str) -> str:
    return http_url.replace("http://", "ws://") + "/v1/ws"


def _submit(client, name: str, url: str):  # noqa: ANN001, ANN202
    return client.submit(SubmissionCreate(phase="dev", mode="policy_server", name=name, policy_url=url)).submission_id


def test_websocket_policies_are_evaluated_and_ranked(eval_stack, random_policy, reference_policy) -> None:  # noqa: ANN001
    client = eval_stack.client(eval_stack.token("socket-user"))
    ids = {
        "random-ws": _submit(client, "Random-ws", _ws(random_policy.url)),
        "random-http": _submit(client, "Random-http", random_policy.url),
        "reference-ws": _submit(client, "Ours-ws", _ws(reference_policy.url)),
    }
    scores = {}
    for kind, submission_id in ids.items():
        done = wait_ended(client, submission_id, timeout=240)
        assert done.status == "finished", done.failure
        assert done.tasks_done == TASKS and done.step_errors_total == 0
        assert done.policy_info is not None and done.policy_info["name"] in {"random", "reference"}  # the handshake
        scores[kind] = client.leaderboard_entry(submission_id).scores
    def metrics(kind: str) -> dict[str, float]:
        return {k: v for k, v in scores[kind].items() if not k.startswith("step_ms")}

    assert metrics("random-ws") == metrics("random-http")  # the same policy over either protocol
    for kind in ids:  # every act call timed: the per-step latency on the board
        assert 0 < scores[kind]["step_ms_p50"] <= scores[kind]["step_ms_p95"], scores[kind]
    page = client.leaderboard("dev", sort="step_ms_p50")
    assert page.order == "asc" and "step_ms_p95" in page.columns
    assert scores["reference-ws"]["f1@0.2"] > scores["random-ws"]["f1@0.2"] + 0.15
    board = [e.submission_id for e in client.leaderboard("dev", sort="f1@0.2").items]
    assert board.index(ids["reference-ws"]) < board.index(ids["random-ws"])


@pytest.fixture(scope="module")
def misbehaving(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = free_port()
    log = tmp_path_factory.mktemp("misbehaving-socket") / "server.log"
    argv = [sys.executable, "-m", "tests.evaluator.misbehaving_socket", "--port", str(port)]
    env = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    pid = spawn(argv, env=env, log_path=log, pid_path=None)
    wait_http(f"http://127.0.0.1:{port}", pid, log)
    yield f"ws://127.0.0.1:{port}"
    stop(pid, expect=sys.executable)


def _observation() -> PolicyObservation:
    rng = np.random.default_rng(0)
    scene = InlineScene(
        points=rng.uniform(-0.5, 0.5, (3, 2048, 3)).astype(np.float32),
        centres=rng.uniform(0, 3, (3, 3)).astype(np.float32),
        scales=np.ones(3, dtype=np.float32),
    )
    return PolicyObservation(episode_id="e1", step=0, num_objects=3, budget=2, budget_left=2, scene=scene)


async def _act(url: str, timeout_s: float = 2.0) -> object:
    target = await AllowedAddresses(["127.0.0.0/8"]).check(url)
    policy = policy_client(target, timeout_s)
    try:
        return await policy.act(_observation())
    except (PolicyTimeout, PolicyUnreachable) as exc:
        return exc
    finally:
        await policy.aclose()


def test_every_wrong_websocket_answer_is_the_policy_s(misbehaving: str) -> None:
    malformed = {
        "garbage": "not msgpack-numpy",
        "text": "text frame",
        "error": "the policy answered an error",
        "schema": "does not match the protocol",
        "list": "not a map",
        "huge": "larger than",
    }
    for kind, reason in malformed.items():
        answer = asyncio.run(_act(f"{misbehaving}/{kind}"))
        assert isinstance(answer, Malformed) and reason in answer.reason, (kind, answer)
    for kind, failure in (("closes", PolicyUnreachable), ("slow", PolicyTimeout), ("mute", PolicyTimeout)):
        assert isinstance(asyncio.run(_act(f"{misbehaving}/{kind}")), failure), kind
    refused = asyncio.run(_act(f"{misbehaving}/v1/no-such-socket"))  # the handshake is refused
    assert isinstance(refused, PolicyUnreachable) and "unreachable" in str(refused)


def test_the_good_socket_answers_both_calls(misbehaving: str) -> None:
    async def play() -> tuple[object, object, object]:
        policy = policy_client(await AllowedAddresses(["127.0.0.0/8"]).check(f"{misbehaving}/v1/ws"), 5.0)
        try:
            action = await policy.act(_observation())
            end = await policy.predict(EpisodeEnd(episode_id="e1", reason="stopped", interactions=0))
            return action, end, getattr(policy, "metadata", None)
        finally:
            await policy.aclose()

    action, end, metadata = asyncio.run(play())
    assert isinstance(action, PolicyAction) and action.action == "act" and 0 <= (action.object_id or 0) < 3
    assert isinstance(end, PolicyPrediction)
    assert (
        isinstance(metadata, dict) and metadata["protocol"] == "ifr-policy-websocket" and metadata["name"] == "random"
    )


def test_only_http_and_ws_policy_urls_are_taken() -> None:
    allowed = AllowedAddresses(["127.0.0.0/8"])
    assert asyncio.run(allowed.check("ws://127.0.0.1:9/v1/ws")).scheme == "ws"
    for url in ("wss://127.0.0.1:9/v1/ws", "ftp://127.0.0.1/x"):
        with pytest.raises(ValueError, match="http or ws"):
            asyncio.run(allowed.check(url))
