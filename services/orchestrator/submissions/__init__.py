"""Remote evaluation of submitted policies (issue 12): phases with hidden test scenes, submissions in
policy-server and client-driven modes, daily quotas, a Redis Streams queue with a consumer group of
evaluation workers, and the leaderboard. Routes: ``services/orchestrator/api/submissions.py`` and
``api/leaderboard.py``."""
