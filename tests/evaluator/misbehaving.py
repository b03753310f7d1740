"""Policy servers that misbehave, for the evaluator's tests, run as real processes:
``python -m tests.evaluator.misbehaving --kind KIND --port P [...]``.

- ``slow``: answers every act after ``--delay`` seconds (beyond the call timeout: a timeout; below it:
  a slow but valid random policy, for the restart test);
- ``garbage``: answers act with text that is not the protocol;
- ``unknown``: names an object that is not in the scene on its very first act, then plays randomly;
- ``redirect``: answers act with a 307 to ``--target`` (which must never be called);
- ``record``: plays randomly and appends every request body it receives to ``--record`` (JSON lines);
- ``negative``: names object -1 on its first act (once sent on to env, whose 422 ended the submission
  as infra_error and gave the quota back), then plays randomly;
- ``bad-gzip``: answers act with a body its ``Content-Encoding: gzip`` does not decode (once retried as
  an infrastructure failure, then infra_error).
"""

from __future__ import annotations

import argparse
import asyncio
import json

from fastapi import Request
from fastapi.responses import JSONResponse, PlainTextResponse, RedirectResponse, Response

from services.common.codec import BINARY_MEDIA_TYPE, unpack
from services.common.policy_server import protocol_app, run
from services.common.schemas.policy import EpisodeEnd, PolicyAction, PolicyObservation, PolicyPrediction
from services.policies.random import RandomPolicy


class Unknown(RandomPolicy):
    def __init__(self) -> None:
        super().__init__(0)
        self.fooled = False

    async def act(self, observation: PolicyObservation) -> PolicyAction:
        answer = await super().act(observation)
        if not self.fooled:
            self.fooled = True
            return PolicyAction(action="act", object_id=observation.num_objects + 1000)
        return answer


class Slow(RandomPolicy):
    def __init__(self, delay: float) -> None:
        super().__init__(0)
        self.delay = delay

    async def act(self, observation: PolicyObservation) -> PolicyAction:
        await asyncio.sleep(self.delay)
        return await super().act(observation)

    async def predict(self, end: EpisodeEnd) -> PolicyPrediction:
        return await super().predict(end)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--kind", required=True)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--delay", type=float, default=0.0)
    parser.add_argument("--target", default="")
    parser.add_argument("--record", default="")
    args = parser.parse_args()
    policy = {"slow": lambda: Slow(args.delay), "unknown": Unknown}.get(args.kind, lambda: RandomPolicy(0))()
    app = protocol_app(policy)
    fooled = []
    if args.kind in {"garbage", "redirect", "record", "negative", "bad-gzip"}:
        # a middleware answers before the protocol routes do (and sees every body)
        @app.middleware("http")
        async def misbehave(request: Request, call_next):  # noqa: ANN001, ANN202
            if request.url.path == "/v1/act" and args.kind == "garbage":
                return PlainTextResponse("<html>surely not json", status_code=200)
            if request.url.path == "/v1/act" and args.kind == "redirect":
                return RedirectResponse(args.target, status_code=307)
            if request.url.path == "/v1/act" and args.kind == "negative" and not fooled:
                fooled.append(True)
                return JSONResponse({"action": "act", "object_id": -1})
            if request.url.path == "/v1/act" and args.kind == "bad-gzip":
                junk = b"this is not gzip"
                return Response(junk, headers={"content-encoding": "gzip", "content-type": "application/json"})
            if args.kind == "record" and request.method == "POST":
                body = await request.body()
                binary = request.headers.get("content-type", "").startswith(BINARY_MEDIA_TYPE)
                document = unpack(body) if binary else json.loads(body)
                with open(args.record, "a") as out:
                    out.write(
                        json.dumps(
                            {"path": request.url.path, "headers": dict(request.headers), "body": _summary(document)}
                        )
                        + "\n"
                    )
            return await call_next(request)

    run(app, args.host, args.port)


def _summary(node):  # noqa: ANN001, ANN202 - arrays as their shape, the rest as is
    if hasattr(node, "shape") and hasattr(node, "dtype"):
        return {"array": list(node.shape), "dtype": str(node.dtype)}
    if isinstance(node, dict):
        if set(node) == {"datatype", "shape", "data"}:
            return {"array": node["shape"], "dtype": node["datatype"]}
        return {k: _summary(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_summary(v) for v in node]
    return node


if __name__ == "__main__":
    main()
