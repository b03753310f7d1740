import pytest

from services.common.auth import issue_token, token_id, verify_token
from services.common.errors import ApiError

SECRET = "s" * 32


def test_token_carries_subject_and_implied_scopes() -> None:
    p = verify_token(SECRET, issue_token(SECRET, "alice", ["evaluator"]))
    assert p.subject == "alice"
    assert p.has("participant") and p.has("evaluator") and not p.has("admin")


def test_tampered_or_foreign_tokens_are_refused() -> None:
    token = issue_token(SECRET, "alice", ["participant"])
    head, payload, sig = token.split(".")
    forged = issue_token(SECRET, "alice", ["admin"]).split(".")[1]
    for bad in (f"{head}.{forged}.{sig}", issue_token("x" * 32, "alice", ["admin"]), "nonsense"):
        with pytest.raises(ApiError) as err:
            verify_token(SECRET, bad)
        assert err.value.status == 401


def test_expired_token_is_refused() -> None:
    token = issue_token(SECRET, "alice", ["participant"], ttl_seconds=-10)
    with pytest.raises(ApiError) as err:
        verify_token(SECRET, token)
    assert err.value.code == "token_expired"


def test_a_token_verified_before_is_refused_once_it_expires(monkeypatch: pytest.MonkeyPatch) -> None:
    import time
    from types import SimpleNamespace

    from services.common import auth

    token = issue_token(SECRET, "alice", ["participant"], ttl_seconds=60)
    assert verify_token(SECRET, token).subject == "alice"  # its signature is checked once, then remembered
    later = time.time() + 120  # the clock auth reads, moved past the expiry (whole seconds in the claim)
    monkeypatch.setattr(auth, "time", SimpleNamespace(time=lambda: later, monotonic=time.monotonic))
    with pytest.raises(ApiError) as err:
        verify_token(SECRET, token)
    assert err.value.code == "token_expired"


def test_unknown_scope_cannot_be_issued() -> None:
    with pytest.raises(ValueError):
        issue_token(SECRET, "alice", ["root"])


def test_every_token_expires_by_default_admin_soonest() -> None:
    import time

    lifetimes = {}
    for scope in ("participant", "evaluator", "admin"):
        p = verify_token(SECRET, issue_token(SECRET, "alice", [scope]))
        assert p.expires_at is not None
        lifetimes[scope] = p.expires_at - time.time()
    assert 29 * 86400 < lifetimes["participant"] <= 30 * 86400
    assert lifetimes["admin"] < lifetimes["evaluator"] < lifetimes["participant"]


def test_a_token_id_is_readable_from_the_token() -> None:
    token = issue_token(SECRET, "alice", ["participant"])
    assert token_id(token) == verify_token(SECRET, token).token_id
    assert token_id("nonsense") is None
