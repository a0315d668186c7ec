"""Atomic file output: write to a temporary file next to the target, rename on success.

A reader never sees a half-written file, a failed write leaves nothing behind, and an
existing file is only replaced when the caller asked for it (``overwrite=True``).
"""
from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path
from typing import IO, Iterator

from mbcd.errors import InputError, OutputExistsError


def check_writable(path, overwrite: bool = False) -> Path:
    """Raise unless ``path`` may be written: its directory exists, and it does not exist
    (or ``overwrite``). Returns ``Path(path)``."""
    path = Path(path)
    if path.is_dir():
        raise InputError("is a directory; expected a file name to write", file=path)
    if path.exists() and not overwrite:
        raise OutputExistsError("file exists; refusing to replace it (pass --overwrite / "
                                "overwrite=True to replace it)", file=path)
    parent = path.parent
    if not parent.is_dir():
        raise InputError(f"cannot write: directory '{parent}' does not exist", file=path)
    return path


def _create_temp(path: Path) -> Path:
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            # 0o666 & ~umask, like a plain open(path, 'w')
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise InputError("cannot create a temporary file next to it", file=path)  # pragma: no cover


def _commit(tmp: Path, path: Path, overwrite: bool) -> None:
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)  # atomic and refuses to clobber a file created meanwhile
    except FileExistsError:
        raise OutputExistsError("file was created while writing; refusing to replace it "
                                "(pass overwrite=True to replace it)", file=path) from None
    except OSError:
        # file system without hard links: best effort
        if path.exists():
            raise OutputExistsError("file was created while writing; refusing to replace it "
                                    "(pass overwrite=True to replace it)", file=path) from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path, overwrite: bool = False) -> Iterator[Path]:
    """Yield the path of an (empty) temporary file in the target's directory.

    For libraries that want a file name (``savefig``, ``pq.write_table``...). On a clean
    exit the temporary file replaces ``path``; on an exception it is removed.
    """
    path = check_writable(path, overwrite)
    tmp = _create_temp(path)
    try:
        yield tmp
        _commit(tmp, path, overwrite)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path, overwrite: bool = False, mode: str = "w",
                 encoding: str | None = "utf-8", newline: str | None = None) -> Iterator[IO]:
    """Write ``path`` atomically: ``with atomic_write(p) as f: f.write(...)``.

    Yields an open file object (text mode ``'w'`` by default, ``'wb'`` for bytes) on a
    temporary file in the same directory. On success the data are flushed to disk and the
    file is renamed to ``path``; on an exception the temporary file is removed and ``path``
    is untouched. An existing ``path`` raises :class:`~mbcd.errors.OutputExistsError`
    (naming it) unless ``overwrite=True``.
    """
    if mode not in ("w", "wb", "wt"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path, overwrite) as tmp:
        if "b" in mode:
            f = open(tmp, "wb")
        else:
            f = open(tmp, "w", encoding=encoding, newline=newline)
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def write_text(path, text: str, overwrite: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically; refuses to replace an existing file unless
    ``overwrite``. Returns the path."""
    with atomic_write(path, overwrite=overwrite) as f:
        f.write(text)
    return Path(path)
