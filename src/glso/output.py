"""Writing an output file: atomically, and with errors that name the file the user asked for.

Every file glso writes for a user (designs, datasets, models) goes through ``atomic_write``: the content
is written to a temporary file beside the target (``.NAME.XXXX.tmp``), flushed to disk and renamed over
the target, so that a reader (or a kill -9) sees the old file or the new one, never a part. An
operating-system failure on the way (a read-only or missing folder, a full disk, a name that is a
folder) is an ``OutputError`` naming the requested path, never the temporary one, and the temporary
file is removed.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from glso.errors import GlsoError


class OutputError(GlsoError):
    """An output file cannot be written where it was asked for."""


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], *, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (its folders made); when the block ends without an
    error the file there is given ordinary permissions (0666 less the umask), synced to disk and
    renamed to ``path``. Any ``OSError`` is re-raised as ``OutputError`` naming ``path``."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a directory, expected a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({_reason(exc)})") from None
    tmp = Path(name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600
        if fsync:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write ({_reason(exc)})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


__all__ = ["OutputError", "atomic_write"]
