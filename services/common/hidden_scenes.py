"""Ids of the hidden test phase's scenes, shared by the env service (which serves them) and the
evaluator (which evaluates submissions on them).

The hidden scenes are the benchmark's test split (held-out geometry, as in the public test split)
generated from a seed that exists only in the server's configuration (``IFR_EVAL_TEST_SEED``). Their
ids must reveal neither the seed nor the index: an id is an HMAC of (room type, index) keyed by the
seed, so knowing every id of the phase does not let anyone regenerate a scene. The seed must be large
enough that it cannot be found by generating candidate scenes and comparing clouds.
"""

from __future__ import annotations

import hashlib
import hmac

from pydantic import SecretStr

HIDDEN_PREFIX = "hidden"
MIN_HIDDEN_SEED = 2**32
"""Below this a seed could be found by brute force (generate, compare with a scene one has seen)."""


def hidden_scene_id(seed: int, room_type: str, index: int) -> str:
    key = f"ifr-hidden-scenes:{seed}".encode()
    digest = hmac.new(key, f"{room_type}:{index}".encode(), hashlib.sha256).hexdigest()[:20]
    return f"{HIDDEN_PREFIX}-{room_type}-{digest}"


def is_hidden_id(scene_id: str) -> bool:
    return scene_id.startswith(HIDDEN_PREFIX + "-")


def hidden_seed(value: SecretStr | None) -> int | None:
    """The configured seed as an int (None: no hidden phase). ValueError, without echoing the value,
    when it is not an integer of at least ``MIN_HIDDEN_SEED``."""
    if value is None or not value.get_secret_value().strip():
        return None
    text = value.get_secret_value().strip()
    if not (text.isascii() and text.isdigit()) or int(text) < MIN_HIDDEN_SEED:  # int("²") fails, echoing it
        raise ValueError(
            f"IFR_EVAL_TEST_SEED must be an integer >= 2**32 (e.g. `python -c 'import secrets; "
            f"print(secrets.randbits(63))'`); the configured value is not ({len(text)} characters)"
        )
    return int(text)
