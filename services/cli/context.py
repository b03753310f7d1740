"""What every `ifr` command needs to find the system: service URLs and the token secret, from the
environment first, then from the local stack's ``var/stack.env`` (so commands work after `make up`)."""

from __future__ import annotations

import os
from pathlib import Path

from services.stack.local import SERVICES, URL_VARS, LocalStack, address, load_env_file


def stack_root() -> Path:
    """``IFR_VAR_DIR``, else ``./var`` if it holds a stack, else the ``var/`` of the checkout this
    package runs from: so `ifr token issue` works from any directory after `make up`."""
    if "IFR_VAR_DIR" in os.environ:
        return Path(os.environ["IFR_VAR_DIR"])
    local = Path("var")
    if (local / "stack.env").exists():
        return local
    checkout = Path(__file__).resolve().parents[2] / "var"
    return checkout if (checkout / "stack.env").exists() else local


def environment() -> dict[str, str]:
    return {**load_env_file(stack_root() / "stack.env"), **os.environ}


def service_urls() -> dict[str, str]:
    env = environment()
    return {name: env.get(URL_VARS[name]) or address(name, env).url for name in SERVICES}


def local_stack() -> LocalStack:
    return LocalStack(stack_root())
