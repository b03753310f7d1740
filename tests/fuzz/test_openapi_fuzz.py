"""A schema fuzzer (schemathesis) over each service's OpenAPI document, against the real services as
processes, with a participant's and an admin's token: no request it makes may be answered 5xx.

Bounded (``EXAMPLES`` per operation and token) so the whole run stays within a couple of minutes;
marked ``slow``. A 503 would only be honest while a dependency is down, and none is here.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from services.stack.local import SERVICES
from services.stack.processes import wait_ready

EXAMPLES = 20
# the tiny network on the env's 2048-point clouds; the rate limit is tested on its own and would only
# cut the fuzzer short here
TINY_MODEL = {
    "IFR_MODEL_INIT_PRESET": "tiny",
    "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}',
    "IFR_MODEL_INFERENCE_PER_MINUTE": "1000000",
    "IFR_MODEL_INFERENCE_BURST": "1000",
}

MODES = (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)  # valid input, and input that breaks the schema
# (document, method, path) of the operations whose negative pass drew no case at all (Unsatisfiable: no
# parameter or body in them can break the schema, e.g. only plain string path parameters). That is the
# document's doing, not the token's or the services' state, so once one role has searched (hundreds of
# rejected draws, 1-3 s an operation: a third of the fuzzer's time) the other sends the same nothing
# without searching again.
NOTHING_TO_BREAK: set[tuple[str, str, str]] = set()

pytestmark = pytest.mark.slow


@pytest.fixture
def services(start_service) -> Iterator[dict[str, str]]:  # noqa: ANN001
    # started side by side, then waited for: one's imports run while another waits on its own
    env = start_service("env", wait=False)
    model = start_service("model", extra_env=TINY_MODEL, wait=False)
    orchestrator = start_service("orchestrator", wait=False)
    evaluator = start_service("evaluator", wait=False)
    handles = (env, model, orchestrator, evaluator)
    for handle in handles:
        wait_ready(handle.url, timeout=120, pid=handle.pid, log_path=handle.log_path)
    assert {h.name for h in handles} == set(SERVICES)  # every service of the system is fuzzed
    yield {handle.name: handle.url for handle in handles}


def _fuzz(base_url: str, token: str, statuses: list[int]) -> list[str]:  # noqa: C901 - one loop
    """Every 5xx the fuzzer provoked, as 'METHOD path -> status: body'; ``statuses`` gets every status."""
    schema = schemathesis.openapi.from_url(f"{base_url}/openapi.json")
    found: list[str] = []
    headers = {"authorization": f"Bearer {token}"}
    operations = [result.ok() for result in schema.get_all_operations()]
    served = {k: v for k, v in schema.raw_schema.items() if k != "servers"}  # the same document on any port
    document = hashlib.sha256(json.dumps(served, sort_keys=True).encode()).hexdigest()
    for operation, mode in [(op, mode) for op in operations for mode in MODES]:
        key = (document, operation.method, operation.path)
        if mode is GenerationMode.NEGATIVE and key in NOTHING_TO_BREAK:
            continue

        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            database=None,
            phases=[Phase.explicit, Phase.generate],
            suppress_health_check=list(HealthCheck),
        )
        @given(case=operation.as_strategy(generation_mode=mode))
        def run(case) -> None:  # noqa: ANN001
            response = case.call(base_url=base_url, headers=headers, timeout=30)
            statuses.append(response.status_code)
            if response.status_code >= 500:
                found.append(f"{case.method} {case.formatted_path} -> {response.status_code}: {response.text[:300]}")

        try:
            run()
        except Unsatisfiable:  # nothing to break in an operation without parameters or body
            assert mode is GenerationMode.NEGATIVE
            NOTHING_TO_BREAK.add(key)
    return found


@pytest.mark.parametrize("role", ["participant", "admin"])
def test_no_request_the_fuzzer_makes_is_a_server_error(services, tokens, role) -> None:
    statuses: dict[str, list[int]] = {name: [] for name in services}
    errors = {name: _fuzz(url, tokens[role], statuses[name]) for name, url in services.items()}
    assert not any(errors.values()), errors
    print({name: {s: seen.count(s) for s in sorted(set(seen))} for name, seen in statuses.items()})
    for name, seen in statuses.items():  # the fuzzer reached every service, and got past its auth
        assert any(200 <= s < 300 for s in seen), (name, sorted(set(seen)))
