"""Reading and writing the studio's own files safely: bounded reads of regular files only, atomic
writes, and removal of the temporaries a killed writer left behind.

Every temporary this module makes (a file or a folder) is named `.<name>.<pid>.<random>.tmp`
beside its target, so the next run can tell a temporary of
a dead process (removed) from one a live writer is still filling (kept).
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import tempfile
import time
from pathlib import Path

from studio.errors import StudioError

#: A temporary whose writer's pid cannot be read (or is of another machine) is stale after a day.
STALE_TMP_AGE_S = 3600.0

_TMP_RE = re.compile(r"^\..+\.(\d+)\.[a-z0-9_]{8}\.tmp$")
#: Temporaries of earlier versions, without the writer's pid: judged by age alone.
_OLD_TMP_RE = re.compile(r"^\..+\.[a-z0-9_]{8}\.(tmp|partial)$")


class FileError(StudioError, OSError):
    """A file could not be read or written: names the path and the reason."""


def describe_os_error(exc: OSError) -> str:
    """One line for an OSError: the path (shortened) and the system's reason."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    path = exc.filename if exc.filename is not None else None
    if path is None:
        return reason
    text = os.fsdecode(path) if isinstance(path, bytes | os.PathLike) else str(path)
    return f"{quote_path(text)}: {reason}"


def quote_path(text: str | os.PathLike[str], limit: int = 120) -> str:
    """repr() of a path, cut in the middle when longer than `limit` characters."""
    s = os.fspath(text)
    if len(s) > limit:
        s = s[: limit // 2] + "…" + s[-limit // 2:]
    return repr(s)


def read_regular_file(path: str | os.PathLike[str], max_bytes: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most `max_bytes`.

    A FIFO, a device or a folder is refused before anything is read (a FIFO would block a
    plain `open()` forever), and no more than `max_bytes + 1` bytes are ever read.

    Raises:
        FileError: missing, unreadable, not a regular file, or too large; names the path.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise FileError(f"cannot read {what} {quote_path(p)}: {exc.strerror}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "not a regular file"
            raise FileError(f"cannot read {what} {quote_path(p)}: it is {kind}; give a regular file")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except FileError:
        raise
    except OSError as exc:
        raise FileError(f"cannot read {what} {quote_path(p)}: {exc.strerror}") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise FileError(f"{what} {quote_path(p)} is over {max_bytes} bytes; allowed: at most {max_bytes}")
    return b"".join(chunks)


def _tmp_prefix(name: str) -> str:
    return f".{name}.{os.getpid()}."


def write_atomic(path: str | os.PathLike[str], content: bytes | str) -> Path:
    """Write a file so that a reader sees either the old or the whole new content, never a part.

    Raises:
        OSError: the folder cannot be made or written (the CLI reports it on one line); no
            temporary is left behind.
    """
    p = Path(path)
    if not p.name:
        raise FileError(f"cannot write {quote_path(p)}: give a file name")
    p.parent.mkdir(parents=True, exist_ok=True)
    data = content.encode("utf-8") if isinstance(content, str) else content
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(p.name), suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def make_temp_dir(target: str | os.PathLike[str]) -> Path:
    """A new temporary folder beside `target` (same file system, so it can be renamed onto it)."""
    t = Path(target)
    t.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=_tmp_prefix(t.name or "out"), suffix=".tmp", dir=t.parent))


def _is_stale(entry: Path, now: float) -> bool:
    match = _TMP_RE.match(entry.name)
    if match is None and _OLD_TMP_RE.match(entry.name) is None:
        return False
    try:
        age_s = now - entry.lstat().st_mtime
    except OSError:
        return False
    if match is None:
        return age_s > STALE_TMP_AGE_S
    pid = int(match.group(1))
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True  # its writer is gone
    except (PermissionError, OverflowError):
        pass  # alive under another user, or not a pid: fall back to the age
    return age_s > STALE_TMP_AGE_S


def remove_stale_temporaries(directory: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporaries (files and folders) a killed writer left in `directory`; returns them.

    Temporaries of live processes are kept; a folder that cannot be listed is left alone.
    """
    d = Path(directory)
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(d.iterdir())
    except OSError:
        return removed
    for entry in entries:
        if not _is_stale(entry, now):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except OSError:
            continue
        removed.append(entry)
    return removed


def prepare_output_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Create the folder (and its parents) and prove it writable, before a long job writes to it.

    Raises:
        FileError: empty path, a file in the way, or the folder cannot be made or written; names
            the path and the system's reason.
    """
    if not os.fspath(path).strip():
        raise FileError(f"{what} '' is not allowed; give a folder name")
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=_tmp_prefix("write-test"), suffix=".tmp", dir=p)
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:
        raise FileError(f"cannot use {what} {quote_path(p)}: a file is in the way") from None
    except OSError as exc:
        raise FileError(f"cannot write to {what} {quote_path(p)}: {exc.strerror or exc}") from None
    return p


def prepare_output_file(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """Check, before a long job, that `path` can be written (its folder is created and probed).

    Raises:
        FileError: empty path, a folder of that name, or an unwritable folder.
    """
    if not os.fspath(path).strip():
        raise FileError(f"{what} '' is not allowed; give a file name")
    p = Path(path)
    if p.is_dir():
        raise FileError(f"cannot write {what} {quote_path(p)}: it is a folder")
    prepare_output_dir(p.parent if str(p.parent) else ".", f"folder of the {what}")
    return p
