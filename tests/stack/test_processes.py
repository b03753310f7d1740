"""Files the stack writes are private to the user, and logs rotate instead of growing without end."""

from __future__ import annotations

import stat
import sys
import time
from pathlib import Path

from services.stack.processes import rotate, spawn, stop


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_a_spawned_process_log_and_files_are_not_world_readable(tmp_path: Path) -> None:
    made = tmp_path / "made.txt"
    code = f"open({str(made)!r}, 'w').write('secret'); print('done', flush=True)"
    pid = spawn([sys.executable, "-c", code], env={}, log_path=tmp_path / "log" / "x.log", pid_path=None)
    for _ in range(100):
        if made.exists() and "done" in (tmp_path / "log" / "x.log").read_text():
            break
        time.sleep(0.05)
    stop(pid, timeout=10)
    assert _mode(tmp_path / "log" / "x.log") == 0o600
    assert _mode(made) & 0o077 == 0


def test_redis_aof_is_private(redis_server, redis_url) -> None:
    files = [p for p in Path(redis_server.directory).rglob("*") if p.is_file()]
    assert files and all(_mode(p) & 0o077 == 0 for p in files), {str(p): oct(_mode(p)) for p in files}
    assert _mode(Path(redis_server.directory)) == 0o700


def test_a_large_log_is_rotated_keeping_a_few(tmp_path: Path) -> None:
    log = tmp_path / "env.log"
    for round_ in range(5):
        log.write_text(f"round {round_}\n" * 100)
        rotate(log, max_bytes=10, keep=3)
    assert not log.exists()
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert kept == ["env.log.1", "env.log.2", "env.log.3"]
    assert (tmp_path / "env.log.1").read_text().startswith("round 4")
