"""Redis connections. Key names: ``ifr:<owner>:<kind>:<id>`` (owner = the service that writes them),
replay streams ``ifr:replay:<name>``. Values are JSON or codec bytes, never pickle."""

from __future__ import annotations

from redis.asyncio import Redis
from redis.exceptions import RedisError


def open_redis(url: str) -> Redis:
    """An asyncio client with short timeouts, so a dead Redis shows in /readyz within a second or two
    instead of hanging requests."""
    return Redis.from_url(
        url,
        socket_connect_timeout=1.0,
        socket_timeout=2.0,
        health_check_interval=5,
        retry_on_timeout=False,
    )


async def redis_problem(redis: Redis) -> str | None:
    """None when Redis answers PING, else the reason (for /readyz)."""
    try:
        await redis.ping()
    except (RedisError, OSError) as exc:
        return f"redis unreachable: {exc.__class__.__name__}: {exc}"
    return None
