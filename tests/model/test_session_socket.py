"""Robot sessions over the websocket (real env and model service processes): the same beliefs as over
REST for the same scene and observations, errors a client can act on, many clients at once."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import redis
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from services.common.auth import RevokedTokens, issue_token, token_id
from services.common.clients.model import ModelClient
from services.common.clients.session_socket import SessionSocket, socket_url
from services.common.errors import ApiError
from services.common.msgpack_numpy import packb, plain, unpackb
from tests.model._api_data import make_scene

TINY = {"IFR_MODEL_INIT_PRESET": "tiny"}


@pytest.fixture
def model(start_service, env):  # noqa: ANN001, ANN201
    return start_service("model", extra_env=TINY)


def test_a_websocket_session_gives_the_beliefs_of_a_rest_session(model, tokens) -> None:  # noqa: ANN001
    scene = make_scene(9, seed=11)
    steps = [[1], [], [0, 2], [5]]
    rest = ModelClient(model.url, tokens["participant"])
    over_rest = [rest.create_session(scene=scene, budget=6)]
    with SessionSocket(model.url, tokens["participant"]) as socket:
        meta = socket.metadata
        assert meta["protocol"] == "ifr-session-websocket" and meta["ready"] is True
        assert meta["model_version"] == over_rest[0].model_version and meta["n_points"] == 128
        over_ws = [socket.start(scene=scene, budget=6)]
        assert socket.last_timing["infer_ms"] > 0 and socket.last_timing["prev_total_ms"] is None
        for changed in steps:
            object_id = over_ws[-1].next_object
            assert object_id is not None and object_id == over_rest[-1].next_object
            over_ws.append(socket.observe(object_id, changed))
            over_rest.append(rest.observe(over_rest[-1].session_id, object_id, changed))
        assert socket.last_timing["prev_total_ms"] > 0
    for a, b in zip(over_ws, over_rest, strict=True):
        np.testing.assert_allclose(a.belief, b.belief, atol=1e-6)
        assert (a.steps, a.touched, a.next_object, a.stop, a.budget_left) == (
            b.steps,
            b.touched,
            b.next_object,
            b.stop,
            b.budget_left,
        )
    # the websocket's session is a session like any other: REST reads it, a new connection carries it on
    read = rest.session(over_ws[-1].session_id)
    np.testing.assert_array_equal(read.belief, over_ws[-1].belief)
    with SessionSocket(model.url, tokens["participant"]) as again:
        resumed = again.resume(over_ws[-1].session_id)
        assert resumed.steps == len(steps)
        untouched = next(i for i in range(9) if i not in resumed.touched)
        assert again.observe(untouched, []).steps == len(steps) + 1


def test_bad_requests_get_an_error_frame_and_the_connection_stays(model, tokens) -> None:  # noqa: ANN001
    url = socket_url(model.url)
    with connect(url, additional_headers={"Authorization": f"Bearer {tokens['participant']}"}) as ws:
        assert plain(unpackb(ws.recv(timeout=30)))["protocol"] == "ifr-session-websocket"

        def ask(frame: bytes | str) -> dict:
            ws.send(frame)
            answer = plain(unpackb(ws.recv(timeout=30)))  # type: ignore[arg-type]
            assert "infer_ms" in answer["server_timing"]
            return answer

        assert ask("a text frame")["error"]["code"] == "unsupported_frame"
        assert ask(b"\xc1 not msgpack")["error"]["code"] == "invalid_frame"
        pickled = {"__ndarray__": True, "data": b"\x00" * 8, "dtype": "|O", "shape": [1]}
        assert ask(packb({"scene": {"points": pickled}}))["error"]["code"] == "invalid_frame"
        short = {"__ndarray__": True, "data": b"\x00" * 4, "dtype": "<f4", "shape": [2, 2]}
        assert ask(packb({"scene": {"points": short}}))["error"]["code"] == "invalid_frame"
        missing = ask(packb({"budget": 3}))["error"]
        assert missing["status"] == 422 and missing["code"] == "validation_error"
        assert ask(packb([1, 2]))["error"]["status"] == 422
        # the same connection then starts a session, and a repeated object is the REST route's 409
        started = ask(packb({"scene": make_scene(5, seed=1), "budget_fraction": 1.0}))
        assert started["steps"] == 0 and started["belief"].shape == (5, 5)
        assert ask(packb({"object_id": 2, "changed": [1]}))["steps"] == 1
        repeat = ask(packb({"object_id": 2, "changed": []}))["error"]
        assert (repeat["status"], repeat["code"]) == (409, "already_observed")
        beyond = ask(packb({"object_id": 7, "changed": []}))["error"]
        assert (beyond["status"], beyond["code"]) == (422, "unknown_object")


def test_a_bad_token_is_told_why_and_closed(model, tokens) -> None:  # noqa: ANN001
    for headers, code in (({}, "missing_token"), ({"Authorization": "Bearer nonsense"}, "invalid_token")):
        with connect(socket_url(model.url), additional_headers=headers) as ws:
            assert plain(unpackb(ws.recv(timeout=30)))["error"]["code"] == code
            with pytest.raises(ConnectionClosed) as closed:
                ws.recv(timeout=30)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    with pytest.raises(ApiError) as refused:
        SessionSocket(model.url, "nonsense")
    assert refused.value.code == "invalid_token"
    # openpi's client sends its api_key as 'Api-Key <key>': taken as the token
    with connect(socket_url(model.url), additional_headers={"Authorization": f"Api-Key {tokens['participant']}"}) as ws:
        assert plain(unpackb(ws.recv(timeout=30)))["protocol"] == "ifr-session-websocket"


def test_a_token_revoked_while_connected_is_refused_at_its_next_request(model, auth_secret, redis_url) -> None:  # noqa: ANN001
    token = issue_token(auth_secret, "revoked-robot", ["participant"])
    with SessionSocket(model.url, token) as socket:
        state = socket.start(scene=make_scene(6, seed=2), budget_fraction=1.0)
        with redis.Redis.from_url(redis_url) as r:  # what `ifr token revoke` writes
            r.hset(RevokedTokens.KEY, str(token_id(token)), str(time.time() + 3600))
        deadline, refused = time.monotonic() + 15, None
        for object_id in range(6):  # each service re-reads the revocations every 2 s
            try:
                socket.observe(object_id, [])
            except ApiError as exc:
                refused = exc
                break
            assert time.monotonic() < deadline
            time.sleep(1.0)
        assert refused is not None and (refused.status, refused.code) == (401, "token_revoked"), refused
        with pytest.raises(ApiError) as closed:  # and the connection is closed
            socket.observe(5, [])
        assert closed.value.code == "connection_closed"
    assert state.steps == 0


def test_eight_robots_at_once(model, auth_secret) -> None:  # noqa: ANN001
    """Eight clients, each its own participant token (one token may have two requests in flight),
    play whole sessions at the same time; each gets what it would alone."""
    scene = make_scene(10, seed=4)

    def play(k: int) -> tuple[list[int], np.ndarray]:
        with SessionSocket(model.url, issue_token(auth_secret, f"robot{k}", ["participant"])) as socket:
            state = socket.start(scene=scene, budget=5)
            while not state.stop and state.next_object is not None:
                state = socket.observe(state.next_object, [(state.next_object + 1) % 10])
            return state.touched, state.belief

    with ThreadPoolExecutor(8) as pool:
        played = list(pool.map(play, range(8)))
    touched, belief = played[0]
    assert len(touched) == 5
    for other_touched, other_belief in played[1:]:
        assert other_touched == touched
        np.testing.assert_allclose(other_belief, belief, atol=1e-6)
