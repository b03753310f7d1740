"""`ifr token issue` from a directory that is not the checkout, with the secret in a file; and
`ifr token revoke` refusing without a stack, in one line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from services.common.auth import TokenLimits, verify_token

ROOT = Path(__file__).resolve().parents[2]


def _ifr(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "services.cli.main", *args], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=60,
    )


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    env["PYTHONPATH"] = str(ROOT)
    return env


def test_issue_from_any_directory_with_a_secret_file(tmp_path: Path) -> None:
    secret = "k" * 32
    (tmp_path / "stack.env").write_text(f"IFR_AUTH_SECRET={secret}\n")
    elsewhere = tmp_path / "somewhere"
    elsewhere.mkdir()
    done = _ifr(["token", "issue", "--subject", "alice", "--secret-file", str(tmp_path / "stack.env")],
                elsewhere, _clean_env())
    assert done.returncode == 0, done.stderr
    principal = verify_token(secret, done.stdout.strip())
    assert principal.subject == "alice" and principal.expires_at is not None
    assert f"token id {principal.token_id}" in done.stderr and principal.limits is None

    # a training-fit token: limits of its own, signed into it
    args = ["token", "issue", "--subject", "rl", "--secret-file", str(tmp_path / "stack.env")]
    fit = _ifr([*args, "--inference-per-minute", "60000", "--inference-in-flight", "8"], elsewhere, _clean_env())
    assert fit.returncode == 0, fit.stderr
    assert verify_token(secret, fit.stdout.strip()).limits == TokenLimits(60000.0, 1000, 8)
    alone = _ifr([*args, "--inference-burst", "5"], elsewhere, _clean_env())
    assert alone.returncode != 0 and "--inference-per-minute" in alone.stderr


def test_issue_from_any_directory_with_the_secret_in_the_environment(tmp_path: Path) -> None:
    env = {**_clean_env(), "IFR_AUTH_SECRET": "e" * 32}
    done = _ifr(["token", "issue", "--subject", "bob", "--scope", "admin"], tmp_path, env)
    assert done.returncode == 0 and verify_token("e" * 32, done.stdout.strip()).has("admin")


def test_without_a_secret_one_line_says_what_to_do(tmp_path: Path) -> None:
    env = {**_clean_env(), "IFR_VAR_DIR": str(tmp_path / "var")}
    for args in (["token", "issue", "--subject", "bob"], ["token", "revoke", "0123abcd"]):
        done = _ifr(args, tmp_path, env)
        assert done.returncode == 2 and "Traceback" not in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and "make up" in done.stderr


def test_every_command_with_the_stack_down_says_what_to_run_in_one_line(tmp_path: Path) -> None:
    from services.stack.redis_server import free_port

    env = {**_clean_env(), "IFR_VAR_DIR": str(tmp_path / "var"), "IFR_AUTH_SECRET": "d" * 32}
    env.update({var: str(free_port()) for var in ("IFR_ENV_PORT", "IFR_MODEL_PORT", "IFR_ORCH_PORT")})
    for args in (["demo"], ["status"], ["logs"], ["token", "revoke", "0123abcd"]):
        done = _ifr(args, tmp_path, env)
        assert done.returncode != 0 and "Traceback" not in done.stderr, (args, done.stderr)
        assert "make up" in done.stderr, (args, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1, (args, done.stderr)
