# The model service. Build from the repository root: docker compose build model
FROM python:3.11-slim-bookworm

# CPU-only torch: the default wheel index serves a multi-GB CUDA build.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

RUN useradd --create-home --uid 10001 app
WORKDIR /app
COPY pyproject.toml README.md ./
COPY services ./services
RUN pip install --extra-index-url "${TORCH_INDEX_URL}" torch==2.13.0 && pip install .
RUN mkdir -p /data/models && chown app:app /data/models

USER app
EXPOSE 8002
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=5 \
  CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8002/readyz', timeout=2)"
CMD ["python", "-m", "services.model"]
