"""Logging: one JSON object per line, carrying the request id of the request being served (so a 500
can be found from its response), the service and the logger. Health probes stay out of INFO: the
HTTP clients' per-request lines (httpx logs every readiness probe the model makes of env) are
WARNING and up only."""

from __future__ import annotations

import contextvars
import json
import logging
import os
import sys
import time
from logging.handlers import RotatingFileHandler
from pathlib import Path

request_id_var: contextvars.ContextVar[str] = contextvars.ContextVar("request_id", default="-")

QUIET_LOGGERS = ("httpx", "httpcore", "uvicorn.access")
"""Loggers that write a line per request at INFO; kept at WARNING unless the service logs at DEBUG."""


class _RequestIdFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = request_id_var.get()
        return True


class JsonLines(logging.Formatter):
    """``{"time", "service", "level", "request_id", "logger", "message"[, "exception"]}`` per line."""

    def __init__(self, service: str) -> None:
        super().__init__()
        self.service = service

    def format(self, record: logging.LogRecord) -> str:
        line = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created)) + f".{int(record.msecs):03d}Z",
            "service": self.service,
            "level": record.levelname,
            "request_id": getattr(record, "request_id", "-"),
            "logger": record.name,
            "message": record.getMessage(),
        }
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line, ensure_ascii=False)


LOG_ROTATE_BYTES = 16 * 1024 * 1024
LOG_BACKUPS = 3


class _PrivateRotatingFile(RotatingFileHandler):
    """Every file it opens, first or after a rotation, is mode 600 whatever the umask."""

    def _open(self):  # noqa: ANN202 - logging's own signature
        stream = super()._open()
        os.chmod(self.baseFilename, 0o600)
        return stream


def log_handler(service: str, log_file: Path | None, max_bytes: int = LOG_ROTATE_BYTES) -> logging.Handler:
    """JSON lines to ``log_file``, rotated at ``max_bytes`` (``LOG_BACKUPS`` kept), or to stderr."""
    handler: logging.Handler
    if log_file is None:
        handler = logging.StreamHandler(sys.stderr)
    else:
        log_file.parent.mkdir(parents=True, exist_ok=True)
        handler = _PrivateRotatingFile(log_file, maxBytes=max_bytes, backupCount=LOG_BACKUPS, encoding="utf-8")
    handler.addFilter(_RequestIdFilter())
    handler.setFormatter(JsonLines(service))
    return handler


def configure_logging(service: str, level: str = "INFO", log_file: Path | None = None) -> None:
    """JSON lines on stderr, or into ``log_file`` with rotation (the local stack names
    ``var/log/<service>.log``). Idempotent."""
    root = logging.getLogger()
    quiet = logging.DEBUG if level.upper() == "DEBUG" else logging.WARNING
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(quiet)
    if any(getattr(h, "_ifr", False) for h in root.handlers):
        root.setLevel(level.upper())
        return
    handler = log_handler(service, log_file)
    handler._ifr = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level.upper())
