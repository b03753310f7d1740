"""What must hold whatever a participant or its policy does, each against the running stack."""

from __future__ import annotations

import asyncio
import json
import threading
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
import redis as redis_sync

from services.common.clients.env import EnvClient
from services.common.errors import ApiError
from services.common.schemas.submissions import SubmissionCreate
from services.evaluator.addresses import AddressRefused, AllowedAddresses
from tests.evaluator.conftest import TEST_QUOTA, wait_ended


def _bearer(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


@pytest.fixture(scope="module")
def alice_and_bob(eval_stack):  # noqa: ANN001, ANN201
    """alice's client-mode test submission with task 0's episode open; bob is another participant."""
    alice, bob = eval_stack.token("alice-sec"), eval_stack.token("bob-sec")
    client = eval_stack.client(alice)
    submission = client.submit(SubmissionCreate(phase="test", mode="client", name="alice"))
    episode = client.open_task(submission.submission_id, 0)
    return alice, bob, submission, episode


def test_a_participant_cannot_read_ground_truth_or_states_of_hidden_scenes(eval_stack, alice_and_bob) -> None:
    alice, _, submission, _ = alice_and_bob
    hidden = submission.tasks[0].scene_id
    env = eval_stack.env.url
    truth = httpx.get(f"{env}/v1/scenes/{hidden}/ground-truth", headers=_bearer(alice))
    assert truth.status_code == 403 and truth.json()["error"]["code"] == "insufficient_scope"
    view = httpx.get(f"{env}/v1/scenes/{hidden}", headers=_bearer(alice))
    assert view.status_code == 200
    document = view.json()
    assert set(document) == {
        "scene_id",
        "room_type",
        "split",
        "num_objects",
        "object_ids",
        "points",
        "centres",
        "scales",
    }
    assert document["scene_id"] == hidden
    # and no episode of its own on a hidden scene (one per task, with the phase's budget)
    own = httpx.post(f"{env}/v1/episodes", json={"scene_id": hidden, "budget_fraction": 1.0}, headers=_bearer(alice))
    assert own.status_code == 403 and own.json()["error"]["code"] == "hidden_scene"
    behalf = httpx.post(f"{env}/v1/episodes", json={"scene_id": hidden, "owner": "alice-sec"}, headers=_bearer(alice))
    assert behalf.status_code == 403


def test_hidden_scenes_are_in_no_listing_and_the_seed_in_no_answer(eval_stack, alice_and_bob) -> None:
    alice, _, submission, episode = alice_and_bob
    hidden_ids = {t.scene_id for t in submission.tasks}
    with EnvClient(eval_stack.env.url, alice) as env:
        listed = {s.scene_id for s in env.iter_scenes(split="test")}
    assert listed and not listed & hidden_ids and not any(i.startswith("hidden-") for i in listed)
    evaluator, env_url = eval_stack.evaluator.url, eval_stack.env.url
    answers = [
        httpx.get(f"{evaluator}/v1/phases", headers=_bearer(alice)).text,
        httpx.get(f"{evaluator}/v1/submissions/{submission.submission_id}", headers=_bearer(alice)).text,
        httpx.get(f"{evaluator}/v1/leaderboard?phase=test").text,
        httpx.get(f"{evaluator}/openapi.json").text,
        httpx.get(f"{evaluator}/readyz").text,
        httpx.get(f"{env_url}/readyz").text,
        httpx.get(f"{env_url}/openapi.json").text,
        httpx.get(f"{env_url}/v1/episodes/{episode.episode_id}", headers=_bearer(alice)).text,
        httpx.get(f"{env_url}/v1/scenes/{submission.tasks[0].scene_id}", headers=_bearer(alice)).text,
    ]
    seed = eval_stack.hidden_seed
    assert not any(seed in text for text in answers)
    assert not any(f"-s{seed}" in text for text in answers)


def test_a_participant_cannot_reach_another_ones_submissions_or_episodes(eval_stack, alice_and_bob) -> None:
    _, bob, submission, episode = alice_and_bob
    bob_client = eval_stack.client(bob)
    sid = submission.submission_id
    for call in (
        lambda: bob_client.submission(sid),
        lambda: bob_client.open_task(sid, 0),
        lambda: bob_client.predict(sid, 0, []),
    ):
        with pytest.raises(ApiError) as refused:
            call()
        assert refused.value.status == 404  # the same answer as an unknown id
    assert sid not in {s.submission_id for s in bob_client.submissions().items}
    env = eval_stack.env.url
    for method, path in (("GET", ""), ("POST", "/interactions"), ("DELETE", "")):
        body = {"object_id": 0} if method == "POST" else None
        answer = httpx.request(method, f"{env}/v1/episodes/{episode.episode_id}{path}", json=body, headers=_bearer(bob))
        assert answer.status_code == 404


def test_concurrent_interactions_cannot_push_an_evaluation_episode_past_its_budget(eval_stack, alice_and_bob) -> None:
    alice, _, submission, _ = alice_and_bob
    client = eval_stack.client(alice)
    episode = client.open_task(submission.submission_id, 3)  # a 20% task
    url = f"{eval_stack.env.url}/v1/episodes/{episode.episode_id}/interactions"
    start = threading.Barrier(min(episode.num_objects, 30))

    def touch(object_id: int) -> int:
        start.wait()
        return httpx.post(url, json={"object_id": object_id}, headers=_bearer(alice), timeout=30).status_code

    objects = list(range(min(episode.num_objects, 30)))
    with ThreadPoolExecutor(len(objects)) as pool:
        codes = list(pool.map(touch, objects))
    assert codes.count(200) == episode.budget < len(objects)
    assert set(codes) == {200, 409}
    with EnvClient(eval_stack.env.url, alice) as env:
        assert len(env.get_episode(episode.episode_id).interactions) == episode.budget


def test_a_policy_server_receives_only_what_the_agent_may_see(eval_stack, start_policy, tmp_path) -> None:
    record = tmp_path / "received.jsonl"
    recorder = start_policy("tests.evaluator.misbehaving", "--kind", "record", "--record", str(record))
    client = eval_stack.client(eval_stack.token())
    submitted = client.submit(
        SubmissionCreate(phase="test", mode="policy_server", name="recorder", policy_url=recorder.url)
    )
    assert wait_ended(client, submitted.submission_id).status == "finished"
    received = [json.loads(line) for line in record.read_text().splitlines()]
    acts = [r["body"] for r in received if r["path"] == "/v1/act"]
    ends = [r["body"] for r in received if r["path"] == "/v1/predict"]
    assert acts and ends
    for body in acts:
        assert set(body) <= {"episode_id", "step", "num_objects", "budget", "budget_left", "scene", "revealed"}
        if "scene" in body:
            assert set(body["scene"]) == {"points", "centres", "scales"}
            assert body["scene"]["points"]["array"][1:] == [2048, 3]
        if "revealed" in body:
            assert set(body["revealed"]) == {"object_id", "changed"}
            assert all(isinstance(j, int) for j in body["revealed"]["changed"])  # ids only, no states
    assert all(set(body) == {"episode_id", "reason", "interactions"} for body in ends)
    text = record.read_text()
    for leak in ("hidden-", "scene_id", "category", "isToggled", "adjacency", "relations", eval_stack.hidden_seed):
        assert leak not in text
    env_episodes = set()
    for r in received:
        assert "authorization" not in r["headers"]  # no token is ever sent to a policy
        env_episodes.add(r["body"].get("episode_id"))
    assert len(env_episodes) == submitted.tasks_total  # one opaque id per episode


@pytest.mark.parametrize(
    "url",
    [
        "http://10.0.0.1:9100",
        "http://0.0.0.0:9100",
        "http://[::ffff:10.1.2.3]:9100",
        "http://169.254.169.254/latest/meta-data",
        "https://127.0.0.1:9100",
        "http://user:pw@127.0.0.1:9100",
        "ftp://127.0.0.1/",
        "http://no-such-host.invalid:9100",
        "http://127.0.0.1:9100/\x00",  # accepted once, then refused by the HTTP client (infra_error)
        "http://ü.localhost:9100",
    ],
)
def test_a_submission_cannot_name_an_address_outside_the_allowed_set(eval_stack, url: str) -> None:
    client = eval_stack.client(eval_stack.token())
    with pytest.raises(ApiError) as refused:
        client.submit(SubmissionCreate(phase="dev", mode="policy_server", name="x", policy_url=url))
    assert refused.value.status == 422 and refused.value.code == "policy_url_not_allowed"


def test_the_systems_own_services_are_refused_even_on_loopback(eval_stack) -> None:
    client = eval_stack.client(eval_stack.token())
    redis_port = eval_stack.redis_url.rsplit(":", 1)[1].split("/")[0]
    orchestrator = eval_stack.evaluator.env["IFR_ORCH_URL"]
    own = [eval_stack.env.url, eval_stack.model.url, orchestrator, eval_stack.evaluator.url]
    own.append(f"http://127.0.0.2:{redis_port}")
    for url in own:
        with pytest.raises(ApiError) as refused:
            client.submit(SubmissionCreate(phase="dev", mode="policy_server", name="x", policy_url=url))
        assert "own services" in refused.value.message


def test_a_name_resolving_to_any_address_outside_the_set_is_refused() -> None:
    """DNS: every address a name resolves to must be allowed (a name that also resolves to a private
    address is refused), and the checked address is the one connected to."""
    names = {"mixed.example": ["127.0.0.1", "10.0.0.7"], "good.example": ["127.0.0.5"]}

    async def resolver(host: str, port: int) -> list[str]:
        return names[host]

    allowed = AllowedAddresses(["127.0.0.0/8"], resolver=resolver)
    with pytest.raises(AddressRefused, match="10.0.0.7"):
        asyncio.run(allowed.check("http://mixed.example:9100"))
    target = asyncio.run(allowed.check("http://good.example:9100/prefix/"))
    assert (target.base_url, target.host_header) == ("http://127.0.0.5:9100/prefix", "good.example:9100")


def test_secrets_never_appear_in_logs(eval_stack) -> None:
    logs = eval_stack.logs()
    assert logs  # the services did log
    password = redis_sync.Redis.from_url(eval_stack.redis_url).connection_pool.connection_kwargs["password"]
    for secret in (eval_stack.secret, password, eval_stack.hidden_seed, "ifr1."):
        assert secret not in logs


@pytest.mark.parametrize("kind", ["negative", "bad-gzip"])
def test_a_malformed_answer_is_never_the_systems_fault(eval_stack, start_policy, kind: str) -> None:
    """Each of these answers once ended a test-phase submission as infra_error, which gave its quota
    slot back after the policy had seen hidden scenes: with them, 5 of 5 submissions against a quota of
    3. Now each is the policy's failed step, and the submission counts against the quota."""
    participant = f"quota-{kind}"
    client = eval_stack.client(eval_stack.token(participant))
    policy = start_policy("tests.evaluator.misbehaving", "--kind", kind)
    request = SubmissionCreate(phase="test", mode="policy_server", name=kind, policy_url=policy.url)
    done = wait_ended(client, client.submit(request).submission_id, timeout=120)
    assert done.failure is None or done.failure.category == "policy_error", done.failure
    reasons = [e.reason for e in done.step_errors]
    if kind == "negative":
        assert done.status == "finished" and done.step_errors_total == 1
        assert "object_id" in reasons[0] and "greater than or equal to 0" in reasons[0], reasons
    else:
        assert done.status == "failed" and "could not be decoded" in reasons[0], reasons
    for _ in range(TEST_QUOTA - 1):  # the slot stays used: one more fills the quota, the next is refused
        client.submit(SubmissionCreate(phase="test", mode="client", name="fill"))
    with pytest.raises(ApiError) as over:
        client.submit(SubmissionCreate(phase="test", mode="client", name="over"))
    assert over.value.status == 429


def test_pages_of_submissions_take_only_tokens_the_api_gave(eval_stack) -> None:
    client = eval_stack.client(eval_stack.token("pager"))
    made = [client.submit(SubmissionCreate(phase="dev", mode="client", name=f"p{i}")).submission_id for i in range(3)]
    first = client.submissions(limit=2)
    assert first.next_page_token is not None
    rest = client.submissions(limit=2, page_token=first.next_page_token)
    assert [s.submission_id for s in first.items + rest.items] == made[::-1] and rest.next_page_token is None
    for made_up in ("5", "1e9", "1766400000.25"):  # each once answered as an empty page
        with pytest.raises(ApiError) as refused:
            client.submissions(limit=2, page_token=made_up)
        assert refused.value.status == 422, made_up
