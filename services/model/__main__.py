"""``python -m services.model``: the model service on IFR_MODEL_HOST:IFR_MODEL_PORT (default 8002)."""

import os

# Before torch is imported: idle OpenMP threads must sleep, or they take the cores the job worker needs.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from services.common.serve import serve  # noqa: E402
from services.model.config import ModelSettings  # noqa: E402
from services.model.main import create_app  # noqa: E402

# Settings() reads every value from the environment (mypy cannot see that).
if __name__ == "__main__":
    serve(create_app, ModelSettings())  # type: ignore[call-arg]
