# The one base image of the three services: Python, CPU torch, the dependencies and the code.
# Build it first (make images does): docker-compose build base
FROM python:3.11-slim-bookworm

# CPU-only torch: the default wheel index serves a multi-GB CUDA build.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
# pyproject extras to install too: "[ray]" for the image of a Ray cluster's pods (deploy/kuberay/)
ARG EXTRAS=""
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

RUN useradd --create-home --uid 10001 app
WORKDIR /app
COPY pyproject.toml setup.py README.md ./
COPY services ./services
# gcc only while installing: it compiles the sampling kernel (services/nets/_sampling.c).
# Editable, as `make setup` installs: the services run from /app, whose `services` comes first on
# sys.path, so the compiled kernel must sit in that tree (a plain install puts it in site-packages only)
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
 && pip install --extra-index-url "${TORCH_INDEX_URL}" torch==2.13.0 && pip install -e ".${EXTRAS}" \
 && apt-get purge -y gcc libc6-dev && apt-get autoremove -y && rm -rf /var/lib/apt/lists/*
RUN mkdir -p /data/benchmark /data/models && chown app:app /data/benchmark /data/models
USER app
