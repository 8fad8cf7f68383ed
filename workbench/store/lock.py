"""Advisory file locks (``fcntl.flock``): held while a unit is written, released by the kernel on death."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from types import TracebackType

from workbench.core.errors import StoreError

__all__ = ["FileLock"]


class FileLock:
    """An exclusive ``flock`` on ``path`` (created when missing; never deleted, so no inode races).

    Locks taken through different :class:`FileLock` objects exclude each other, within one process
    too. The descriptor is close-on-exec, so child processes do not inherit the lock.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, *, blocking: bool = True) -> bool:
        """Take the lock; wait for it when ``blocking``, else return False when another holder has it."""
        if self._fd is not None:
            raise StoreError(f"lock {self.path} is already held by this writer")
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as err:
            msg = f"cannot open lock file {self.path} ({err.strerror}); check permissions"
            raise StoreError(msg) from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            return False
        except OSError as err:
            os.close(fd)
            raise StoreError(f"cannot lock {self.path} ({err.strerror})") from err
        self._fd = fd
        return True

    def release(self) -> None:
        """Release the lock (no-op when not held)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)  # closing the only descriptor releases the flock

    def __enter__(self) -> FileLock:
        self.acquire()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()
