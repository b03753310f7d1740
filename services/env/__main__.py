"""``python -m services.env``: the environment service on IFR_ENV_HOST:IFR_ENV_PORT (default 8001)."""

from services.common.serve import serve
from services.env.config import EnvSettings
from services.env.main import create_app

# Settings() reads every value from the environment (mypy cannot see that).
if __name__ == "__main__":
    serve(create_app, EnvSettings())  # type: ignore[call-arg]
