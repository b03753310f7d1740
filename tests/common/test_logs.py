"""Log lines are JSON with the request id; per-request lines of HTTP clients (health probes) stay
out of INFO."""

from __future__ import annotations

import json
import logging

from services.common.logs import JsonLines, configure_logging, request_id_var


def test_a_log_line_is_json_with_the_request_id() -> None:
    record = logging.LogRecord("ifr.test", logging.ERROR, __file__, 1, "boom %s", ("now",), None)
    token = request_id_var.set("req-7")
    try:
        record.request_id = request_id_var.get()
        line = json.loads(JsonLines("env").format(record))
    finally:
        request_id_var.reset(token)
    assert line["request_id"] == "req-7" and line["service"] == "env" and line["message"] == "boom now"
    assert line["level"] == "ERROR" and line["time"].endswith("Z")


def test_http_clients_per_request_lines_are_not_info() -> None:
    configure_logging("model", "INFO")
    assert not logging.getLogger("httpx").isEnabledFor(logging.INFO)
    configure_logging("model", "DEBUG")
    assert logging.getLogger("httpx").isEnabledFor(logging.DEBUG)
    configure_logging("model", "INFO")


def test_a_log_file_rotates_and_is_private(tmp_path) -> None:
    import stat

    from services.common.logs import LOG_BACKUPS, log_handler

    path = tmp_path / "log" / "env.log"
    handler = log_handler("env", path, max_bytes=2000)
    logger = logging.getLogger("ifr.test.rotation")
    logger.addHandler(handler)
    logger.propagate = False
    try:
        for k in range(200):
            logger.warning("line %d of a long run", k)
    finally:
        logger.removeHandler(handler)
        handler.close()
    files = sorted(p.name for p in path.parent.iterdir())
    assert files == ["env.log", *(f"env.log.{i}" for i in range(1, LOG_BACKUPS + 1))]
    assert path.stat().st_size <= 2000 and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert json.loads(path.read_text().splitlines()[-1])["message"] == "line 199 of a long run"
