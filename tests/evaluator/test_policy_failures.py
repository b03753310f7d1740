"""Policies that misbehave, as real processes: one too slow (timeout), one answering garbage (failed
steps, then policy_error), one naming an object the scene does not have (a failed step, recorded, the
rest scored), one that is not there at all, one answering with a redirect (never followed)."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, HTTPServer

import pytest

from services.common.errors import ApiError
from services.common.schemas.submissions import SubmissionCreate
from tests.evaluator.conftest import CALL_TIMEOUT_S, MAX_FAILED_STEPS, TASKS, wait_ended

MODULE = "tests.evaluator.misbehaving"


def _evaluate(eval_stack, url: str, encoding: str = "json"):  # noqa: ANN001, ANN202
    client = eval_stack.client(eval_stack.token())
    request = SubmissionCreate(phase="dev", mode="policy_server", name="bad", policy_url=url, encoding=encoding)
    return wait_ended(client, client.submit(request).submission_id, timeout=120)


def test_a_policy_slower_than_the_call_timeout_fails_with_timeout(eval_stack, start_policy) -> None:
    slow = start_policy(MODULE, "--kind", "slow", "--delay", str(CALL_TIMEOUT_S + 3))
    done = _evaluate(eval_stack, slow.url)
    assert done.status == "failed" and done.failure is not None
    assert done.failure.category == "timeout", done.failure
    assert "within 3 s" in done.failure.message and "per-call timeout" in done.failure.what_to_do
    assert done.results == []


def test_garbage_answers_are_failed_steps_with_their_reason_then_a_policy_error(eval_stack, start_policy) -> None:
    garbage = start_policy(MODULE, "--kind", "garbage")
    done = _evaluate(eval_stack, garbage.url)
    assert done.status == "failed" and done.failure is not None and done.failure.category == "policy_error"
    assert done.step_errors_total > MAX_FAILED_STEPS
    assert all("answer is not JSON" in e.reason for e in done.step_errors if "prediction" not in e.reason)
    assert done.step_errors[0].task == 0 and done.step_errors[0].step == 0
    # what its owner can act on: the last refused answer, and what to do about it
    assert done.failure.last_policy_error and "answer is not JSON" in done.failure.last_policy_error
    assert "ifr evaluate" in done.failure.what_to_do


def test_an_unknown_object_is_one_failed_step_and_the_rest_is_scored(eval_stack, start_policy) -> None:
    unknown = start_policy(MODULE, "--kind", "unknown")
    done = _evaluate(eval_stack, unknown.url, encoding="binary")
    assert done.status == "finished", done.failure
    assert done.step_errors_total == 1
    (error,) = done.step_errors
    assert (error.task, error.step) == (0, 0) and "is not in this scene" in error.reason
    assert done.tasks_done == TASKS and done.results


def test_a_policy_server_that_is_not_there_is_refused_before_the_quota_is_charged(eval_stack, start_policy) -> None:
    gone = start_policy("services.policies.random")
    from services.stack.processes import stop

    stop(gone.pid)
    client = eval_stack.client(eval_stack.token("nobody-home"))
    for url in (gone.url, gone.url.replace("http://", "ws://") + "/v1/ws"):
        with pytest.raises(ApiError) as refused:
            client.submit(SubmissionCreate(phase="test", mode="policy_server", name="gone", policy_url=url))
        error = refused.value
        assert error.status == 422 and error.code == "policy_handshake_failed", error
        assert "unreachable" in error.message and "nothing was charged" in error.message
    assert client.submissions().items == []  # no record, no quota slot: the test phase's quota is untouched


def test_a_policy_server_without_the_handshake_routes_is_refused(eval_stack, start_policy) -> None:
    """A server that answers /v1/act but not /healthz and /v1/info (an HTTP server of some other API)."""

    class OtherApi(_Witness):
        hits: list[str] = []  # noqa: RUF012 - its own list, not the redirect test's witness

    witness = HTTPServer(("127.0.0.1", 0), OtherApi)
    threading.Thread(target=witness.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{witness.server_address[1]}"
        with pytest.raises(ApiError) as refused:
            eval_stack.client(eval_stack.token()).submit(
                SubmissionCreate(phase="dev", mode="policy_server", name="other", policy_url=url)
            )
    finally:
        witness.shutdown()
    assert refused.value.code == "policy_handshake_failed" and "/v1/info" in refused.value.message


class _Witness(BaseHTTPRequestHandler):
    hits: list[str] = []

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        self.hits.append(self.path)
        self.send_response(200)
        self.end_headers()

    do_GET = do_POST

    def log_message(self, *args: object) -> None:
        pass


def test_a_redirect_is_never_followed(eval_stack, start_policy) -> None:
    witness = HTTPServer(("127.0.0.1", 0), _Witness)
    threading.Thread(target=witness.serve_forever, daemon=True).start()
    try:
        target = f"http://127.0.0.1:{witness.server_address[1]}/v1/act"
        redirecting = start_policy(MODULE, "--kind", "redirect", "--target", target)
        done = _evaluate(eval_stack, redirecting.url)
    finally:
        witness.shutdown()
    assert _Witness.hits == []  # the evaluator never went where the redirect pointed
    assert done.status == "failed" and done.failure.category == "policy_error"
    assert "redirects are not followed" in done.step_errors[0].reason
