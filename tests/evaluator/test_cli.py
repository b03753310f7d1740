"""``ifr submit`` / ``ifr submissions`` / ``ifr leaderboard`` as a participant, and ``ifr evaluate``: the
dev phase played locally with the evaluator's code gives the dev submission's figures exactly."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from services.cli.main import app as cli
from tests.evaluator.conftest import ROOM_TYPES, SCENES_PER_ROOM


def _env(eval_stack, tmp_path, **extra: str) -> dict[str, str]:  # noqa: ANN001
    return {
        "IFR_VAR_DIR": str(tmp_path / "no-stack"),
        "IFR_EVALUATOR_URL": eval_stack.evaluator.url,
        "IFR_ENV_URL": eval_stack.env.url,
        **extra,
    }


def test_submit_list_leaderboard_and_a_local_run_that_matches_the_dev_submission(
    eval_stack, random_policy, tmp_path
) -> None:
    runner = CliRunner()
    participant = _env(eval_stack, tmp_path, IFR_TOKEN=eval_stack.token("cli-erin"))
    submitted = runner.invoke(
        cli, ["submit", "--policy-url", random_policy.url, "--name", "cli-random", "--json"], env=participant
    )
    assert submitted.exit_code == 0, submitted.output
    submission = json.loads(submitted.stdout[submitted.stdout.index("{") :])
    assert submission["status"] == "finished"

    listed = runner.invoke(cli, ["submissions"], env=participant)
    assert listed.exit_code == 0 and submission["submission_id"] in listed.output and "finished" in listed.output
    shown = runner.invoke(cli, ["submissions", submission["submission_id"]], env=participant)
    assert "bathroom" in shown.output and "bedroom" in shown.output

    board = runner.invoke(cli, ["leaderboard", "--phase", "dev"], env=_env(eval_stack, tmp_path))
    assert board.exit_code == 0 and submission["submission_id"] in board.output and "F1 @20%" in board.output

    # the local run: an operator's secret (the participant's own stack) mints the evaluator token
    local = _env(eval_stack, tmp_path, IFR_AUTH_SECRET=eval_stack.secret)
    args = ["evaluate", "--policy-url", random_policy.url, "--scenes", str(SCENES_PER_ROOM), "--json"]
    for room_type in ROOM_TYPES.split(","):
        args += ["--room-type", room_type]
    ran = runner.invoke(cli, args, env=local)
    assert ran.exit_code == 0, ran.output
    figures = json.loads(ran.stdout.strip().splitlines()[-1])
    entry = runner.invoke(cli, ["leaderboard", "--phase", "dev", "--json"], env=_env(eval_stack, tmp_path))
    ranked = {e["submission_id"]: e for e in json.loads(entry.stdout)["items"]}
    board = {k: v for k, v in ranked[submission["submission_id"]]["scores"].items() if not k.startswith("step_ms")}
    assert figures["scores"] == board  # the same scores (the board adds the policy's per-step latency)
    assert figures["errors"] == []


def test_the_local_run_refuses_an_address_outside_the_allowed_set(eval_stack, tmp_path) -> None:
    local = _env(eval_stack, tmp_path, IFR_AUTH_SECRET=eval_stack.secret)
    ran = CliRunner().invoke(cli, ["evaluate", "--policy-url", "http://10.9.9.9:9100"], env=local)
    assert ran.exit_code == 2 and "outside the allowed networks" in ran.output
