"""``python -m services.model``: the model service on IFR_MODEL_HOST:IFR_MODEL_PORT (default 8002)."""

from services.common.serve import serve
from services.model.config import ModelSettings
from services.model.main import create_app

# Settings() reads every value from the environment (mypy cannot see that).
if __name__ == "__main__":
    serve(create_app, ModelSettings())  # type: ignore[call-arg]
