"""Writing files: an ``OSError`` from any writer (``np.savetxt``, ``savefig``, ``write_text``,
``open``, ``mkdir``) becomes an [``OutputPathError``][ambient.OutputPathError] that names the
path, what is wrong with it and the fix, instead of the operating system's bare message."""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path

from ._errors import OutputPathError


@contextlib.contextmanager
def writing(
    path: str | os.PathLike, what: str = "file", *, directory: bool = False
) -> Iterator[Path]:
    """Run the writes of ``path`` inside this block; an ``OSError`` raised there becomes an
    [``OutputPathError``][ambient.OutputPathError] (``what`` names the file in the message:
    ``"CSV file"``, ``"figure"``; ``directory``: ``path`` is meant to be a directory). Yields
    ``Path(path)`` (an open file, which savefig and savetxt also take, as it is)."""
    if not isinstance(path, str | os.PathLike):
        yield path  # type: ignore[misc]
        return
    path = Path(path)
    try:
        yield path
    except OutputPathError:
        raise
    except OSError as e:
        raise output_error(path, e, what, directory=directory) from None


def make_directory(path: str | os.PathLike, what: str = "output directory") -> Path:
    """``mkdir -p path``, with an [``OutputPathError``][ambient.OutputPathError] when a file
    stands at ``path`` or above it, or the parent cannot be written. Returns ``Path(path)``."""
    with writing(path, what, directory=True) as p:
        p.mkdir(parents=True, exist_ok=True)
    return p


def output_error(path: Path, e: OSError, what: str, *, directory: bool = False) -> OutputPathError:
    """The [``OutputPathError``][ambient.OutputPathError] for ``e``, raised while writing
    ``path``: the cause read from the error and from what is on disk now."""
    blocker = _file_above(path)
    if blocker is not None:
        why = f"{blocker} is a file, not a directory"
        fix = f"remove or rename {blocker}, or choose another path"
    elif not directory and (e.errno == errno.EISDIR or path.is_dir()):
        why = f"{path} is a directory"
        fix = "give the path of a file (inside it, say), or remove the directory"
    elif directory and path.exists() and not path.is_dir():
        why = f"{path} is a file, not a directory"
        fix = "give the path of a directory, or remove the file"
    elif e.errno == errno.ENOENT:
        missing = _missing_ancestor(path)
        why = f"the directory {missing} does not exist"
        fix = f"create it first (mkdir -p {path.parent}), or choose another path"
    elif e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        why = f"it is read-only ({e.strerror})"
        fix = "change its permissions or those of its directory, or choose another path"
    else:
        why = e.strerror or type(e).__name__
        fix = "free the space or fix the path, or choose another path"
    err = OutputPathError(f"Cannot write the {what} {path}: {why}. Fix: {fix}.")
    err.errno = e.errno  # an OSError of the same kind, read by `except OSError` callers
    return err


def _file_above(path: Path) -> Path | None:
    """The nearest ancestor of ``path`` that exists and is not a directory, if any."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _missing_ancestor(path: Path) -> Path:
    """The highest ancestor of ``path`` that does not exist (``path.parent`` when all do)."""
    missing = path.parent
    for parent in path.parents:
        if parent.exists():
            break
        missing = parent
    return missing
