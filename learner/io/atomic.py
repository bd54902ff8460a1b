"""Atomic file writes: a reader sees the old file or the new one, never a half-written one.

Every file the learner writes (demonstration CSVs, environments, tubes) goes through
:func:`atomic_write`: the bytes go to a temporary file in the destination folder, are flushed
to disk with ``fsync``, and the temporary file is renamed over the destination with
:func:`os.replace`, which is atomic on POSIX and Windows when both paths are on the same file
system (which they are, being in the same folder).

A writer killed between creating its temporary file and the rename (SIGKILL, a power cut)
leaves that file behind; the next :func:`atomic_write` to the same destination removes it
(:func:`sweep_stale`): the temporary file's name carries the id of the process that made it,
and a file whose process no longer runs is stale.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import time
from pathlib import Path

OLD_TMP_AGE = 3600.0
"""A temporary file without a process id in its name (an older writer's) is stale after this
long [s]."""


def atomic_write(path: str | Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` so that the file is either fully replaced or left untouched.

    Missing parent folders are created (like ``mkdir -p``). A ``str`` is encoded as UTF-8.
    The temporary file ``.<name>.<pid>-<random>.tmp`` lives beside ``path`` and is removed when
    anything fails (encoding, a full disk, a file-size limit, an interrupt); the previous
    content of ``path``, if any, is then still there, byte for byte. A new file gets the
    permissions ``open()`` would give it (``0o666`` minus the umask); an existing file is
    replaced by a new inode with those permissions.

    After the rename the folder itself is fsynced where the platform allows it, so the new
    name survives a power cut. Before writing, the stale temporary files of earlier writes to
    ``path`` that were interrupted are removed (:func:`sweep_stale`).

    Args:
        path: the destination file.
        data: the complete new content.

    Raises:
        TypeError: ``data`` is neither ``bytes`` nor ``str``.
        UnicodeEncodeError: ``data`` is a ``str`` that UTF-8 cannot encode (lone surrogates).
        OSError: the folder cannot be created or the file cannot be written or renamed.
    """
    if isinstance(data, str):
        payload = data.encode("utf-8")
    elif isinstance(data, bytes | bytearray | memoryview):
        payload = bytes(data)
    else:
        raise TypeError(f"atomic_write needs bytes or str, got {type(data).__name__}")
    target = Path(path)
    folder = target.parent
    folder.mkdir(parents=True, exist_ok=True)
    sweep_stale(target)
    tmp = folder / f".{target.name}.{os.getpid()}-{secrets.token_hex(6)}.tmp"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    fd = os.open(tmp, flags, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(folder)


def sweep_stale(path: str | Path) -> list[Path]:
    """Remove the temporary files that interrupted writes to ``path`` left beside it.

    A file ``.<name>.<pid>-<random>.tmp`` is stale when process ``pid`` no longer runs (this
    process's own are in-flight writes of its threads and stay); one named
    ``.<name>.<random>.tmp`` (without a process id, from before) when it is older than
    :data:`OLD_TMP_AGE`. Files that cannot be removed are left alone.

    Args:
        path: the destination file whose temporary files to sweep.

    Returns:
        The files removed.
    """
    target = Path(path)
    pattern = re.compile(
        r"\." + re.escape(target.name) + r"\.(?:(?P<pid>[0-9]+)-)?[0-9a-f]{12}\.tmp"
    )
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is None:
            continue
        pid = match.group("pid")
        if pid is not None:
            if int(pid) == os.getpid() or _running(int(pid)):
                continue
        else:
            try:
                if time.time() - entry.stat().st_mtime < OLD_TMP_AGE:
                    continue
            except OSError:
                continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(Path(entry.path))
    return removed


def _running(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (one of another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


def _fsync_folder(folder: Path) -> None:
    """Flush a folder's entries to disk (POSIX only; a no-op where folders cannot be opened)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)
