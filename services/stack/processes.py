"""Start a process detached into its own session with its log and pid file; stop exactly that pid."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import httpx

LOG_ROTATE_BYTES = 16 * 1024 * 1024
LOG_KEEP = 3


def rotate(log_path: Path, max_bytes: int = LOG_ROTATE_BYTES, keep: int = LOG_KEEP) -> None:
    """``x.log`` -> ``x.log.1`` -> ... -> ``x.log.<keep>`` (dropped) once it exceeds ``max_bytes``."""
    if not log_path.exists() or log_path.stat().st_size <= max_bytes:
        return
    for index in range(keep - 1, 0, -1):
        older = log_path.with_name(f"{log_path.name}.{index}")
        if older.exists():
            older.replace(log_path.with_name(f"{log_path.name}.{index + 1}"))
    log_path.replace(log_path.with_name(f"{log_path.name}.1"))


def spawn(argv: Sequence[str], *, env: Mapping[str, str], log_path: Path, pid_path: Path | None) -> int:
    """Start ``argv`` detached, output appended to ``log_path`` (rotated when large). The log and every
    file the process creates (Redis' AOF, model checkpoints) are private to the user: mode 600."""
    log_path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    rotate(log_path)
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    os.chmod(log_path, 0o600)
    with os.fdopen(fd, "ab") as log:
        proc = subprocess.Popen(
            list(argv), env=dict(env), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True,  # a Ctrl-C in the terminal that ran `make up` must not kill the stack
            umask=0o077,
        )
    if pid_path is not None:
        pid_path.parent.mkdir(parents=True, exist_ok=True)
        pid_path.write_text(f"{proc.pid}\n")
    _children[proc.pid] = proc
    return proc.pid


# Popen objects of processes this interpreter started, so they are reaped (no zombies in tests).
_children: dict[int, subprocess.Popen[bytes]] = {}


def alive(pid: int) -> bool:
    child = _children.get(pid)
    if child is not None:
        return child.poll() is None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not _is_zombie(pid)


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].startswith("Z")
    except OSError:
        return False


def command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def stop(pid: int, *, expect: str | None = None, timeout: float = 10.0) -> bool:
    """SIGTERM, then SIGKILL after ``timeout``. With ``expect``, only a process whose command line
    contains it is signalled, so a recycled pid is never hit. True if the process is gone."""
    if not alive(pid):
        _children.pop(pid, None)
        return True
    if expect is not None and expect not in command_line(pid):
        return True  # the pid now belongs to someone else: ours is long gone
    _signal(pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not alive(pid):
            break
        time.sleep(0.05)
    else:
        _signal(pid, signal.SIGKILL)
        time.sleep(0.1)
    child = _children.pop(pid, None)
    if child is not None:
        child.wait(timeout=5)
    _reap_group(pid, deadline=time.monotonic() + timeout)
    return not alive(pid)


def _reap_group(pgid: int, deadline: float) -> None:
    """Wait until no process of the group is left (a service's worker processes exit after it);
    SIGKILL the stragglers at the deadline. Nothing the stack started may outlive `down`."""
    while time.monotonic() < deadline:
        if not group_alive(pgid):
            return
        time.sleep(0.05)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)


def group_alive(pgid: int) -> bool:
    """Whether a live (not zombie) process of group ``pgid`` is left. A zombie has exited and only
    waits for its new parent to reap it, which some container inits do only every second or two."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(") ", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":  # fields: state, ppid, pgrp, ...
            return True
    return False


def _signal(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)  # the whole session: uvicorn's or redis' helpers go too
    except (ProcessLookupError, PermissionError):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, sig)


def wait_ready(url: str, *, timeout: float, pid: int | None = None, log_path: Path | None = None) -> None:
    """Poll ``url``/readyz until 200. Raises RuntimeError with the log's tail if the process dies or
    the time runs out."""
    deadline = time.monotonic() + timeout
    last = "no answer yet"
    while time.monotonic() < deadline:
        if pid is not None and not alive(pid):
            raise RuntimeError(f"{url}: process {pid} exited\n{_tail(log_path)}")
        try:
            response = httpx.get(f"{url}/readyz", timeout=2.0)
            if response.status_code == 200:
                return
            last = response.text[:300]
        except httpx.HTTPError as exc:
            last = exc.__class__.__name__
        time.sleep(0.2)
    raise RuntimeError(f"{url} not ready after {timeout:.0f} s: {last}\n{_tail(log_path)}")


def _tail(path: Path | None, lines: int = 30) -> str:
    if path is None or not path.exists():
        return ""
    return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
