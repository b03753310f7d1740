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
