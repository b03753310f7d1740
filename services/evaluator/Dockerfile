# The evaluator service, on the shared base image (services/stack/base.Dockerfile): make images.
# compose's evaluator-worker runs the same image as standalone workers (services.evaluator.standalone).
ARG BASE_IMAGE=ifr-explore-base:0.1.0
FROM ${BASE_IMAGE}

EXPOSE 8004
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=5 \
  CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8004/readyz', timeout=2)"
CMD ["python", "-m", "services.evaluator"]
