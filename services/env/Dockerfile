# The env service, on the shared base image (services/stack/base.Dockerfile): make images
ARG BASE_IMAGE=ifr-explore-base:0.1.0
FROM ${BASE_IMAGE}

EXPOSE 8001
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=5 \
  CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8001/readyz', timeout=2)"
CMD ["python", "-m", "services.env"]
