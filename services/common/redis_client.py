"""Redis connections, to one Redis server or to a Redis Cluster, and the key naming both share.

Key names: ``ifr:<owner>:<kind>:{<id>}[:<part>]`` (owner = the service that writes them). The braces
are Redis Cluster's hash tag: only the part inside them picks the key's slot, so every key of one
entity (an episode and its observations, a session and its lock, a replay stream and its per-episode
cursors) lands in one slot, and a Lua script or a MULTI over them runs on one node. The rule that
keeps the code cluster-ready: **every script and every transaction touches the keys of one tag only**.

- An entity's keys and a shared index that one script must update atomically with them go under
  the same tag. Where that is a small family (the model's training jobs, the evaluator's submissions,
  quotas, leaderboard and queue), the whole family shares one tag: ``ifr:model:{jobs}:...``,
  ``ifr:sub:{sub}:...``; it is one slot's worth of load, a few commands per job or task.
- Where it is not (an env episode and the replay stream of a whole run), the step is split into one
  script per slot and the modules say how the split keeps each guarantee (``services/env/episodes.py``).
- A key only ever used alone (``ifr:auth:revoked``, a runner's heartbeat) needs no tag.

Replay streams: ``ifr:replay:{<name>}``. Values are JSON or codec bytes, never pickle.

Cluster mode: a URL ``redis+cluster://:PASSWORD@HOST:PORT`` (``rediss+cluster://`` with TLS) names one
node of a Redis Cluster; ``open_redis`` then answers a ``RedisCluster`` client, which finds the other
nodes itself. Any other URL (``redis://``, ``rediss://``, ``unix://``) is one server, as before.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

from redis.asyncio import Redis
from redis.asyncio.cluster import RedisCluster
from redis.exceptions import RedisClusterException, RedisError, ResponseError

log = logging.getLogger("ifr.redis")

RedisClient = Redis | RedisCluster
"""What ``open_redis`` answers; the stores take either (they use the commands both speak)."""

CLUSTER_SCHEMES = {"redis+cluster": "redis", "rediss+cluster": "rediss"}


def cluster_url(url: str) -> str | None:
    """The plain ``redis://`` (or ``rediss://``) form of a cluster URL, None for a single-server URL."""
    scheme, sep, rest = url.partition("://")
    plain = CLUSTER_SCHEMES.get(scheme.lower()) if sep else None
    return None if plain is None else f"{plain}://{rest}"


def open_redis(url: str) -> RedisClient:
    """An asyncio client with short timeouts, so a dead Redis shows in /readyz within a second or two
    instead of hanging requests. A ``redis+cluster://`` URL gives a cluster client (module docstring)."""
    plain = cluster_url(url)
    if plain is not None:
        return RedisCluster.from_url(
            plain,
            socket_connect_timeout=1.0,
            socket_timeout=2.0,
            health_check_interval=5,
        )
    return Redis.from_url(
        url,
        socket_connect_timeout=1.0,
        socket_timeout=2.0,
        health_check_interval=5,
        retry_on_timeout=False,
    )


def is_cluster(redis: RedisClient) -> bool:
    return isinstance(redis, RedisCluster)


async def redis_problem(redis: RedisClient) -> str | None:
    """None when Redis answers PING, else the reason (for /readyz)."""
    try:
        await redis.ping()
    except (RedisError, RedisClusterException, OSError) as exc:
        return f"redis unreachable: {exc.__class__.__name__}: {exc}"
    return None


Rename = tuple[str, Callable[[str], str | None]]
"""A SCAN pattern of keys named before the hash tags, and a key's name now (None: not one of them)."""


async def rename_untagged_keys(redis: RedisClient, done_marker: str, renames: Sequence[Rename]) -> int:
    """Give a service's durable keys written before the hash tags (replay streams, job records,
    submissions) their names now, once per Redis, so a stack's data reads on after an upgrade. Only
    a single server can hold them (a cluster never ran the old names). RENAMENX: a key already under
    its new name is kept; two replicas starting together rename each key once between them. Sets
    ``done_marker`` when done, so later starts cost one EXISTS. Returns how many keys it renamed."""
    if is_cluster(redis) or await redis.exists(done_marker):
        return 0
    renamed = 0
    for pattern, new_name in renames:
        async for raw in redis.scan_iter(match=pattern, count=1000):
            old = raw.decode() if isinstance(raw, bytes) else str(raw)
            new = new_name(old)
            if new is None or new == old:
                continue
            try:
                renamed += bool(await redis.renamenx(old, new))
            except ResponseError:  # renamed meanwhile by another replica
                continue
    await redis.set(done_marker, "1")
    return renamed


async def rename_untagged_keys_at_start(redis: RedisClient, done_marker: str, renames: Sequence[Rename]) -> None:
    """``rename_untagged_keys`` from a service's lifespan: a Redis that is down at start does not stop
    the service (it serves 503s until Redis answers, as before); the next start renames them."""
    try:
        renamed = await rename_untagged_keys(redis, done_marker, renames)
    except (RedisError, RedisClusterException, OSError) as exc:
        log.warning("keys named before the hash tags not renamed yet (%s: %s)", exc.__class__.__name__, exc)
        return
    if renamed:
        log.info("renamed %d keys named before the hash tags", renamed)
