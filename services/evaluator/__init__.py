"""The evaluator service: remote evaluation of submitted policies. Phases with hidden test
scenes, submissions in policy-server and client-driven modes, daily quotas, a Redis Streams queue with
a consumer group of evaluation workers, and the leaderboard.

- ``python -m services.evaluator``: the HTTP service (port 8004; ``main.py``, routes in ``api/``) with
  ``IFR_EVALUATOR_WORKERS`` evaluation workers in process;
- ``python -m services.evaluator.standalone``: more workers, no HTTP (compose's ``evaluator-worker``).

It calls the env service only (an evaluator token: it opens episodes and reads ground truth to score),
and imports no other service's package."""
