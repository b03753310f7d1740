"""One real stack for the remote-evaluation tests (package scope: starting the three services costs
~15 s on this machine): env with a hidden test seed, the model service serving the shipped trained
model (the reference policy's), the evaluator service with small phases (a few scenes of two room
types), and the shipped policy servers as processes. No orchestrator: remote evaluation needs none.
Each test uses its own participant subject, so quotas and listings never mix."""

from __future__ import annotations

import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from services.common.auth import issue_token
from services.common.clients.evaluator import EvaluatorClient
from services.common.schemas.submissions import TERMINAL_SUBMISSION_STATES, Submission
from services.stack.local import PREFIXES, URL_VARS, LocalStack
from services.stack.processes import alive, spawn, stop
from services.stack.redis_server import RedisServer, free_port
from tests.conftest import ServiceHandle

SHIPPED = Path(__file__).resolve().parents[2] / "services" / "model" / "shipped"
ROOM_TYPES = "bathroom,bedroom"
SCENES_PER_ROOM = 5  # per room type: enough for the reference-vs-random gap to be clear
BUDGETS = (0.1, 0.2)
TASKS = 2 * SCENES_PER_ROOM * len(BUDGETS)
FINAL_SCENES_PER_ROOM = 2  # the final phase's hidden scenes, after the test phase's
CALL_TIMEOUT_S = 3.0
MAX_FAILED_STEPS = 5
CLAIM_IDLE_S = 3.0
DEV_QUOTA = 4
TEST_QUOTA = 2
EVAL_WORKERS = 2  # the evaluator service's own; one participant may hold only one of them
SERVICES = ("env", "model", "evaluator")


@dataclass
class PolicyProcess:
    url: str
    pid: int
    log_path: Path

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


@dataclass
class EvalStack:
    env: ServiceHandle
    model: ServiceHandle
    evaluator: ServiceHandle
    secret: str
    hidden_seed: str
    redis_url: str
    root: Path

    def token(self, subject: str | None = None, scope: str = "participant") -> str:
        return issue_token(self.secret, subject or f"p-{uuid.uuid4().hex[:8]}", [scope])

    def client(self, token: str) -> EvaluatorClient:
        return EvaluatorClient(self.evaluator.url, token, timeout=60.0)

    def logs(self) -> str:
        """Every log line of the stack's services and of the policy servers started for it."""
        return "\n".join(p.read_text(errors="replace") for p in sorted(self.root.rglob("*.log*")))


def wait_until(condition: Callable[[], object], timeout: float, what: str, every: float = 0.1) -> object:
    """Poll ``condition`` until it returns something truthy (returned), at most ``timeout`` s; an
    AssertionError naming ``what`` after that."""
    deadline = time.monotonic() + timeout
    while not (value := condition()):
        assert time.monotonic() < deadline, f"{what}: not within {timeout} s"
        time.sleep(every)
    return value


def wait_http(url: str, pid: int, log_path: Path, timeout: float = 30.0) -> None:
    def up() -> bool:
        if not alive(pid):
            raise RuntimeError(f"policy server exited:\n{log_path.read_text(errors='replace')[-2000:]}")
        try:
            return httpx.get(f"{url}/healthz", timeout=1.0).status_code == 200
        except httpx.HTTPError:
            return False

    wait_until(up, timeout, f"policy server at {url} up")


@pytest.fixture(scope="package")
def eval_stack(redis_server: RedisServer, auth_secret: str, data_dir: Path, tmp_path_factory) -> Iterator[EvalStack]:
    assert any(SHIPPED.rglob("weights.safetensors")), f"no shipped model under {SHIPPED}"  # else: a random init
    root = tmp_path_factory.mktemp("eval-stack")
    # fixed, so the hidden scenes (10 of them) are the same every run: a fresh seed per run made the
    # reference-vs-random gap vary with the draw (0.08 on one, above 0.3 on another)
    seed = str(2**62 + 20261218)
    base = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    base.update(
        IFR_REDIS_URL=redis_server.url,
        IFR_AUTH_SECRET=auth_secret,
        IFR_DATA_DIR=str(data_dir),
        IFR_MODEL_STORE=str(root / "models"),
        IFR_MODEL_SHIPPED_DIR=str(SHIPPED),  # the trained model: the reference must beat random
        IFR_EVAL_TEST_SEED=seed,
        IFR_LOG_LEVEL="INFO",
        PYTHONUNBUFFERED="1",
        OMP_NUM_THREADS="1",
        OMP_WAIT_POLICY="PASSIVE",
        IFR_MODEL_INFERENCE_PER_MINUTE="100000",
        IFR_MODEL_INFERENCE_BURST="1000",
        IFR_MODEL_INFERENCE_IN_FLIGHT="8",
        IFR_EVALUATOR_WORKERS=str(EVAL_WORKERS),
        IFR_EVALUATOR_ROOM_TYPES=ROOM_TYPES,
        IFR_EVALUATOR_DEV_SCENES=str(SCENES_PER_ROOM),
        IFR_EVALUATOR_TEST_SCENES=str(SCENES_PER_ROOM),
        IFR_EVALUATOR_FINAL_SCENES=str(FINAL_SCENES_PER_ROOM),
        IFR_EVALUATOR_BUDGETS=",".join(map(str, BUDGETS)),
        IFR_EVALUATOR_DEV_QUOTA=str(DEV_QUOTA),
        IFR_EVALUATOR_TEST_QUOTA=str(TEST_QUOTA),
        IFR_EVALUATOR_CLAIM_IDLE_S=str(CLAIM_IDLE_S),
        IFR_EVALUATOR_POLL_S="0.2",
        IFR_EVALUATOR_POLICY_CALL_TIMEOUT_S=str(CALL_TIMEOUT_S),
        IFR_EVALUATOR_POLICY_MAX_FAILED_STEPS=str(MAX_FAILED_STEPS),
    )
    for name in SERVICES:
        base[f"{PREFIXES[name]}PORT"] = str(free_port())
    for name in SERVICES:
        base[URL_VARS[name]] = f"http://127.0.0.1:{base[PREFIXES[name] + 'PORT']}"
    base[URL_VARS["orchestrator"]] = f"http://127.0.0.1:{free_port()}"  # not started; still not a policy_url
    local = LocalStack(root / "stack", base_env=base)
    handles = [ServiceHandle(name, local, dict(base), label=name) for name in SERVICES]
    try:
        for handle in handles:
            handle.start(timeout=120)
        yield EvalStack(*handles, secret=auth_secret, hidden_seed=seed, redis_url=redis_server.url, root=root)
    finally:
        for handle in reversed(handles):
            handle.stop()


@pytest.fixture(scope="package")
def start_policy(eval_stack: EvalStack):  # noqa: ANN201 - a factory
    """``start_policy("services.policies.random", "--seed", "1", env={...}) -> PolicyProcess``."""
    started: list[PolicyProcess] = []

    def factory(module: str, *args: str, env: dict[str, str] | None = None) -> PolicyProcess:
        port = free_port()
        log_path = eval_stack.root / "policies" / f"{module.rsplit('.', 1)[-1]}-{port}.log"
        base = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
        argv = [sys.executable, "-m", module, "--port", str(port), *args]
        pid = spawn(argv, env={**base, **(env or {})}, log_path=log_path, pid_path=None)
        process = PolicyProcess(f"http://127.0.0.1:{port}", pid, log_path)
        started.append(process)
        wait_http(process.url, pid, log_path)
        return process

    yield factory
    for process in started:
        stop(process.pid, expect=sys.executable)


@pytest.fixture(scope="package")
def random_policy(start_policy) -> PolicyProcess:  # noqa: ANN001
    return start_policy("services.policies.random", "--seed", "0")


@pytest.fixture(scope="package")
def reference_policy(start_policy, eval_stack: EvalStack) -> PolicyProcess:  # noqa: ANN001
    env = {"IFR_POLICY_MODEL_TOKEN": eval_stack.token("reference-policy"), "IFR_POLICY_MODEL_URL": eval_stack.model.url}
    return start_policy("services.policies.reference", env=env)


def wait_ended(client: EvaluatorClient, submission_id: str, timeout: float = 120.0) -> Submission:
    deadline = time.monotonic() + timeout
    while True:
        submission = client.submission(submission_id)
        if submission.status in TERMINAL_SUBMISSION_STATES:
            return submission
        if time.monotonic() > deadline:
            raise AssertionError(f"submission still {submission.status} after {timeout} s: {submission}")
        time.sleep(0.3)
