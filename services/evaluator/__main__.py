"""``python -m services.evaluator``: on IFR_EVALUATOR_HOST:IFR_EVALUATOR_PORT (default 8004)."""

from services.common.serve import serve
from services.evaluator.config import EvaluatorSettings
from services.evaluator.main import create_app

# Settings() reads every value from the environment (mypy cannot see that).
if __name__ == "__main__":
    serve(create_app, EvaluatorSettings())  # type: ignore[call-arg]
