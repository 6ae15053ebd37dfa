"""A local Ray instance must not outlive a killed driver: a watcher process (Linux) that kills the
Ray processes its driver started when the driver dies without saying so (:class:`~lrmpc.eval.executors.RayExecutor`)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys


def start_reaper() -> subprocess.Popen | None:
    """A small watcher process for a local Ray instance (Linux): if this process dies without
    :func:`stop_reaper` (SIGKILL), it kills the Ray processes this process started. Ray's own
    fate-sharing stops the GCS, raylet and workers, but not the raylet's agent processes."""
    if not sys.platform.startswith("linux"):
        return None
    code = "import sys; from lrmpc.eval.ray_reaper import reaper_main; reaper_main(int(sys.argv[1]))"
    try:
        return subprocess.Popen(
            [sys.executable, "-c", code, str(os.getpid())], stdin=subprocess.PIPE, start_new_session=True
        )
    except OSError:
        return None


def stop_reaper(reaper: subprocess.Popen) -> None:
    """The orderly end: tell the watcher not to kill anything, and let it go."""
    with contextlib.suppress(OSError, ValueError):
        reaper.stdin.write(b"ok\n")
        reaper.stdin.close()
    try:
        reaper.wait(timeout=5)
    except subprocess.TimeoutExpired:
        reaper.kill()
        reaper.wait()


def _proc_table() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, start time) of every process (Linux ``/proc``)."""
    table = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"/proc/{entry.name}/stat", "rb") as fh:
                    fields = fh.read().rsplit(b")", 1)[1].split()
                table[int(entry.name)] = (int(fields[1]), fields[19].decode())
            except (OSError, IndexError, ValueError):
                pass
    return table


def _is_ray_process(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            cmd = fh.read().replace(b"\0", b" ")
    except OSError:
        return False
    return cmd.startswith(b"ray::") or b"/ray/" in cmd


def reaper_main(driver: int) -> None:
    """Record the driver's Ray descendants every 0.5 s until stdin says ``ok`` (orderly end: exit) or
    closes without it (the driver died: SIGKILL every recorded process that is still the same one)."""
    import select

    seen: dict[int, str] = {}  # pid -> start time (a reused pid is a different process)
    me = os.getpid()
    while True:
        ready, _, _ = select.select([sys.stdin.buffer], [], [], 0.5)
        if ready:
            line = sys.stdin.buffer.readline()
            if line.strip() == b"ok":
                return
            if line:
                continue
            break  # EOF without "ok": the driver is gone
        table = _proc_table()
        children: dict[int, list[int]] = {}
        for pid, (ppid, _) in table.items():
            children.setdefault(ppid, []).append(pid)
        stack = list(children.get(driver, []))
        while stack:
            pid = stack.pop()
            if pid != me and pid in table:
                if pid not in seen and _is_ray_process(pid):
                    seen[pid] = table[pid][1]
                stack.extend(children.get(pid, []))
    table = _proc_table()
    for pid, start in seen.items():
        if pid in table and table[pid][1] == start:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
