"""A policy websocket server that misbehaves in every way a frame can, one path per way, run as a real
process for the evaluator's tests: ``python -m tests.evaluator.misbehaving_socket --port P``.

``/good`` is the shipped random policy's websocket; each other path sends the metadata frame (except
``/mute``) and then answers every request wrongly: ``/garbage`` bytes that are not msgpack, ``/text`` a
text frame, ``/error`` an error frame, ``/schema`` a map that is not an action, ``/list`` a list,
``/huge`` a frame over the evaluator's size limit, ``/closes`` closes the connection, ``/slow`` answers
after 30 s, ``/mute`` never sends its metadata.
"""

from __future__ import annotations

import argparse
import asyncio

from fastapi import WebSocket

from services.common.msgpack_numpy import packb
from services.common.policy_server import protocol_app, run
from services.evaluator.policy_client import MAX_ANSWER_BYTES
from services.policies.random import RandomPolicy

WRONG = {
    "garbage": b"\xc1 not msgpack",
    "error": packb({"error": {"status": 500, "code": "boom", "message": "the policy crashed"}}),
    "schema": packb({"action": "jump"}),
    "list": packb([1, 2, 3]),
    "huge": packb({"action": "stop", "pad": b"x" * (MAX_ANSWER_BYTES + 1024)}),
}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--host", default="127.0.0.1")
    args = parser.parse_args()
    app = protocol_app(RandomPolicy(0))  # /v1/ws: the good one

    @app.websocket("/{kind}")
    async def misbehave(websocket: WebSocket, kind: str) -> None:
        await websocket.accept()
        if kind == "mute":
            await asyncio.sleep(60)
            return
        await websocket.send_bytes(packb({"protocol": "ifr-policy-websocket", "name": kind}))
        while True:
            await websocket.receive_bytes()
            if kind == "text":
                await websocket.send_text("surely not a frame")
            elif kind == "closes":
                await websocket.close(code=1011)
                return
            elif kind == "slow":
                await asyncio.sleep(30)
            else:
                await websocket.send_bytes(WRONG[kind])

    run(app, args.host, args.port)


if __name__ == "__main__":
    main()
