"""Durable, atomic file-system steps: fsync, atomic file writes, directory exchange.

The one home of "write to a temporary file beside the target, fsync, rename into place": a reader
sees the old file or the new one, never a part, and a crash leaves at most a ``.NAME.tmp-*`` file
that is not the target. :func:`atomic_path` is the general form (for writers that want a path);
the others are it for bytes, text, JSON, Parquet and pickles.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import pickle
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = ["atomic_path", "exchange_dirs", "fsync_dir", "fsync_file", "remove_tree", "write_bytes_atomic",
           "write_json_atomic", "write_parquet_atomic", "write_pickle_atomic", "write_text_atomic"]

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Make a rename or creation inside ``path`` durable (no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; on a clean exit it is fsynced and renamed to
    ``path`` (and the rename made durable), on an error it is removed and ``path`` is untouched."""
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.tmp-")
    tmp = Path(tmp_name)
    try:
        try:
            os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the usual mode
        finally:
            os.close(fd)
        yield tmp
        fsync_file(tmp)
        tmp.replace(path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    fsync_dir(path.parent)


def _umask() -> int:
    """The process's umask, read without changing it (Linux: /proc; else the common 022)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path, doc: object) -> None:
    """Write ``doc`` as indented JSON with sorted keys (and a final newline) to ``path`` atomically."""
    write_text_atomic(path, json.dumps(doc, indent=2, sort_keys=True) + "\n")


def write_pickle_atomic(path: Path, obj: object) -> None:
    """Pickle ``obj`` (highest protocol) to ``path`` atomically."""
    write_bytes_atomic(path, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


def write_parquet_atomic(path: Path, table: pa.Table, **options: Any) -> None:
    """Write ``table`` as Parquet to ``path`` atomically (``options``: ``pyarrow.parquet.write_table``)."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, **options)


def _libc_exchange(a: Path, b: Path) -> bool:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EPERM):
        return False  # kernel or file system without RENAME_EXCHANGE: caller falls back
    raise OSError(code, os.strerror(code), str(a))


def exchange_dirs(a: Path, b: Path) -> bool:
    """Swap two directories in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``).

    Returns False when the platform or file system cannot do it; the caller then falls back to two
    renames.
    """
    return _libc_exchange(a, b)


def remove_tree(path: Path) -> None:
    """Remove a directory tree if it exists (missing entries are fine: another sweeper got there first)."""
    shutil.rmtree(path, ignore_errors=True)
