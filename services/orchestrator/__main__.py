"""``python -m services.orchestrator``: on IFR_ORCH_HOST:IFR_ORCH_PORT (default 8003)."""

from services.common.serve import serve
from services.orchestrator.config import OrchestratorSettings
from services.orchestrator.main import create_app

# Settings() reads every value from the environment (mypy cannot see that).
if __name__ == "__main__":
    serve(create_app, OrchestratorSettings())  # type: ignore[call-arg]
