"""The container build: a small, secret-free context, one base image, ports on loopback by default,
and a compose file docker-compose accepts."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SERVICES = ("env", "model", "orchestrator", "evaluator")


def test_the_build_context_leaves_out_the_venv_data_and_secrets() -> None:
    ignored = {line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()}
    assert {".venv/", "var/", ".env", ".git/"} <= ignored


def test_the_service_images_start_from_one_base_image() -> None:
    for name in SERVICES:
        text = (ROOT / "services" / name / "Dockerfile").read_text()
        assert re.search(r"^FROM \$\{BASE_IMAGE\}$", text, re.M), name
        assert "pip install" not in text  # dependencies live in the base image only
    base = (ROOT / "services" / "stack" / "base.Dockerfile").read_text()
    assert "torch==2.13.0" in base and "USER app" in base


def test_published_ports_are_on_loopback_unless_told_otherwise() -> None:
    compose = (ROOT / "docker-compose.yml").read_text()
    ports = re.findall(r"^\s+ports: \[(.*)\]$", compose, re.M)
    assert len(ports) == len(SERVICES)  # the four HTTP services; evaluator-worker serves none
    assert all(p.startswith('"${IFR_BIND_ADDRESS:-127.0.0.1}:') for p in ports), ports


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="no docker-compose (make test installs it)")
def test_docker_compose_accepts_the_file() -> None:
    env = {**os.environ, "IFR_REDIS_PASSWORD": "p" * 16, "IFR_AUTH_SECRET": "s" * 32}
    done = subprocess.run(["docker-compose", "config", "-q"], cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
