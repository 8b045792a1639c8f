"""Atomic file writing: write to a temporary name beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import re
import socket
import tempfile
from pathlib import Path

_OWNER = re.compile(r"\.(?P<host>[A-Za-z0-9_]+)-p(?P<pid>\d+)-[^./]*\.[^./]+$")


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", socket.gethostname()) or "host"


def temp_owner(path: str | Path) -> tuple[str, int] | None:
    """(host, pid) of the process that made the `atomic_path` temporary ``path``; None for a
    name without an owner."""
    m = _OWNER.search(Path(path).name)
    return (m["host"], int(m["pid"])) if m else None


def owner_alive(owner: tuple[str, int]) -> bool | None:
    """Whether the owner process of a temporary still runs: True/False on this host, None on
    another host (unknown)."""
    host, pid = owner
    if host != _host():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def atomic_path(target: str | Path, suffix: str = ".tmp"):
    """Yield a temporary path next to ``target``; rename it onto ``target`` on success.

    On an exception the temporary file is removed, so a half-written file never carries the
    final name.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    # the owner (host and pid) in the name lets a cleanup tell a live writer's file from a
    # killed one's (`temp_owner`)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{_host()}-p{os.getpid()}-",
                               suffix=suffix, dir=target.parent)
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(target: str | Path, text: str) -> None:
    with atomic_path(target) as tmp:
        tmp.write_text(text)


def remove_stale_temporaries(folder: str | Path, pattern: str = ".*.tmp",
                             older_than_s: float = 3600.0) -> int:
    """Remove the `atomic_path` temporaries in ``folder`` (matching ``pattern``) whose
    writer was killed; returns how many.

    One made on this host goes when its process is gone, at once. One from another host (a
    remote worker), or without an owner in its name, goes only when untouched for
    ``older_than_s`` seconds and no process holds a lock on it (HDF5 locks the files it
    writes), so a slow live writer keeps its file."""
    import fcntl
    import time

    n, now = 0, time.time()
    for p in Path(folder).glob(pattern):
        with contextlib.suppress(OSError):
            owner = temp_owner(p)
            alive = owner_alive(owner) if owner else None
            if alive:
                continue
            if alive is None:
                if now - p.stat().st_mtime <= older_than_s:
                    continue
                fd = os.open(p, os.O_RDONLY)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    continue  # a writer holds it
                finally:
                    os.close(fd)
            p.unlink()
            n += 1
    return n
