"""Writing outputs safely: whole or not at all, never over a file without --overwrite."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from topomap.errors import OutputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: Path, *, overwrite: bool) -> None:
    """Fail before any work if ``path`` cannot be written (exists, folder missing)."""
    if str(path) == "-":
        return
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, expected a file name")
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: exists; pass --overwrite to replace it")
    if not path.parent.exists():
        raise OutputError(f"{path}: folder {path.parent} does not exist")


def atomic_write(path: str | Path, data: bytes, *, overwrite: bool = False) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    ``path == "-"`` writes to stdout. An existing file is replaced only with ``overwrite``.
    """
    if str(path) == "-":
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return
    path = Path(path)
    check_writable(path, overwrite=overwrite)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        if not overwrite and path.exists():
            raise OutputError(f"{path}: exists; pass --overwrite to replace it")
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
