"""The orchestrator: PPO exploration, the explore-train loop and test-time adaptation, calling the env
and model services."""
