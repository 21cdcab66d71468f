"""The lock of a sweep directory: an exclusive ``flock`` that keeps two sweeps from working
in one directory at once (the second waits, then resumes from the first one's chunks)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from .._errors import AmbientWarning

try:  # POSIX; elsewhere sweeps run without a lock
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]


class Lock:
    """An exclusive ``flock`` on ``path``, which exists only while a sweep holds it; waits
    (with a warning) while another sweep holds it. The kernel releases it when the process
    ends, however it ends; a file left by a killed sweep is simply locked again."""

    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = None
        self.held = False
        if fcntl is None:
            return
        warned = False
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError:  # a read-only directory: nothing will be written, so no lock
                return
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if not warned:
                    holder = _read_text(path).strip() or "unknown"
                    warnings.warn(
                        f"{path.parent} is in use by another sweep (pid {holder}); waiting "
                        "for it to finish, then resuming from its chunks.",
                        AmbientWarning,
                        stacklevel=5,
                    )
                    warned = True
                fcntl.flock(fd, fcntl.LOCK_EX)
            # The holder removes the file as it releases it; a lock on a removed file is
            # worth nothing, so take the lock again on the file now at path.
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self.fd, self.held = fd, True
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:
            pass

    def release(self) -> None:
        if self.fd is not None and fcntl is not None:
            try:
                self.path.unlink(missing_ok=True)
            except OSError:  # the directory is gone or was replaced: nothing to remove
                pass
            finally:
                fcntl.flock(self.fd, fcntl.LOCK_UN)
                os.close(self.fd)
                self.fd, self.held = None, False


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""
