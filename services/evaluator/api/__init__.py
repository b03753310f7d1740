"""The evaluator's routers: phases and submissions (submissions.py), the leaderboard (leaderboard.py)."""
