"""A sweep directory: ``manifest.json``, one ``.npz`` per finished chunk, and a lock.

The manifest records the sweep's parameters (compared on resume), and for every chunk file
its row range and SHA-256; a chunk whose file does not match its entry is never used (it is
recomputed on resume and refused by [``ambient.load_batch``][]). Every file is written
through a temporary file and ``os.replace``, so a reader never sees a partial one. A lock
file (``.lock``, ``flock``) keeps two sweeps from working in one directory at once: the second
waits, then resumes from the first one's chunks.
"""

from __future__ import annotations

import errno
import io
import json
import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._errors import AmbientWarning, SweepFileError, SweepVanishedError, SweepWriteError
from .._files import output_error
from .files import FORMAT, MANIFEST, atomic_write, compare, read_manifest, sha256, verify_chunk
from .fingerprint import FINGERPRINT_SCOPE
from .lock import Lock

LOCK = ".lock"


def open_store(directory, params: dict, notes: list[str], *, stacklevel: int = 2) -> Store:
    """The locked ``Store`` of a sweep in ``directory``, after an
    [``AmbientWarning``][ambient.AmbientWarning] listing what the resume fingerprint cannot
    see (``notes``), if anything (``stacklevel`` as for ``warnings.warn``, from the caller)."""
    if notes:
        warnings.warn(
            "The resume fingerprint of this sweep cannot see into "
            + "; ".join(notes[:5])
            + (f"; and {len(notes) - 5} more" if len(notes) > 5 else "")
            + ". A change there between runs will not be noticed: give those values "
            "as metadata= (they are listed in the manifest's not_fingerprinted).",
            AmbientWarning,
            stacklevel=stacklevel + 1,
        )
    return Store(Path(directory), params, notes=notes)


class Store:
    """A sweep directory, locked for the lifetime of this object (call ``close``).

    **Raises:** [``SweepMismatchError``][ambient.SweepMismatchError] when the directory holds
    another sweep; [``SweepFileError``][ambient.SweepFileError] when its manifest cannot be read.
    """

    def __init__(self, directory: Path, params: dict, *, notes: list[str] | None = None):
        self.directory = directory
        self.path = directory / MANIFEST
        # The first OSError met writing here; from then on the sweep goes on in memory
        # (``error`` is raised at the end, with the result).
        self.failure: OSError | None = None
        self.written: list[str] = []
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise output_error(directory, e, "sweep directory", directory=True) from None
        self._lock = Lock(directory / LOCK)
        try:
            self.params = params
            self.notes = list(notes or [])
            if self.path.exists():
                old = read_manifest(self.path)
                compare(self.path, old, params)
                self.table = old["chunks"]
                self.notes = old.get("not_fingerprinted", self.notes)
            else:
                self.table = {}
                try:
                    self._write_manifest()
                except OSError as e:
                    raise output_error(self.path, e, "sweep manifest") from None
            self._pending = 0
            if self._lock.held:  # no sweep is writing here now: temporaries are stale
                for stale in directory.glob(".*.tmp"):
                    if stale.name.startswith((".chunk_", f".{MANIFEST}.")):
                        stale.unlink(missing_ok=True)
        except BaseException:
            self._lock.release()
            raise

    @staticmethod
    def chunk_name(i: int) -> str:
        return f"chunk_{i:06d}.npz"

    def load_finished(
        self, n_chunks: int, bounds: Callable[[int], tuple[int, int]], expected_x0
    ) -> dict[int, dict[str, np.ndarray]]:
        """The chunks whose files match their manifest entries and hold the expected
        initial states (``expected_x0(lo, hi)``); every other chunk file is reported in one
        [``AmbientWarning``][ambient.AmbientWarning] and left to be recomputed."""
        out, bad = {}, []
        for i in range(n_chunks):
            path = self.directory / self.chunk_name(i)
            if not path.exists():
                continue
            try:
                out[i] = verify_chunk(path, self.table.get(path.name), bounds(i))
                lo, hi = bounds(i)
                if not np.array_equal(out[i]["x0"], expected_x0(lo, hi)):
                    raise SweepFileError(
                        f"{path} holds other initial states than rows {lo}:{hi} of this sweep"
                    )
            except SweepFileError as e:
                out.pop(i, None)
                bad.append(str(e).rstrip("."))
        if bad:
            shown = "; ".join(bad[:5]) + (f"; and {len(bad) - 5} more" if len(bad) > 5 else "")
            warnings.warn(
                f"Recomputing {len(bad)} chunk{'s' if len(bad) > 1 else ''} of the sweep in "
                f"{self.directory} that cannot be trusted: {shown}.",
                AmbientWarning,
                stacklevel=3,
            )
        return out

    def write_chunk(self, i: int, arrays: dict[str, np.ndarray], rows: tuple[int, int]) -> None:
        """Write chunk ``i`` (rows ``lo:hi``) and record its checksum in the manifest. Once
        the directory cannot be written (``failure``), nothing more is written: the sweep
        goes on in memory, after one [``AmbientWarning``][ambient.AmbientWarning]."""
        if self.failure is not None:
            return
        name = self.chunk_name(i)
        try:
            buf = io.BytesIO()
            np.savez(buf, **arrays)  # type: ignore[arg-type]
            data = buf.getvalue()
            atomic_write(self.directory / name, lambda f: f.write(data))
            self.written.append(name)
            self.table[name] = {"rows": [int(rows[0]), int(rows[1])], "sha256": sha256(data)}
            self._pending += 1
            # Rewriting the manifest costs its size; after ~100 chunks it is rewritten every
            # 1% of them, so the total stays linear. A chunk written after the last rewrite
            # has no entry if the run is killed, and is then recomputed, never trusted.
            if self._pending >= max(1, len(self.table) // 100):
                self._write_manifest()
        except OSError as e:
            self._fail(e)

    def close(self) -> None:
        """Record every checksum, check that the directory still holds this sweep's files
        (``failure`` is set if not) and release the lock."""
        try:
            if self.failure is None and self._pending:
                self._write_manifest()
            gone = [n for n in (MANIFEST, *self.written) if not (self.directory / n).is_file()]
            if self.failure is None and gone:  # deleted after the last write
                missing = str(self.directory / gone[0])
                self._fail(FileNotFoundError(errno.ENOENT, "No such file", missing), warn=False)
        except OSError as e:
            self._fail(e, warn=False)
        finally:
            self._lock.release()

    def _fail(self, e: OSError, *, warn: bool = True) -> None:
        if self.failure is not None:
            return
        self.failure = e
        if warn:
            warnings.warn(
                f"The sweep directory {self.directory} cannot be written ({e.strerror or e}): "
                "the sweep goes on in memory, and its result comes with the error raised at "
                "the end.",
                AmbientWarning,
                stacklevel=7,  # the caller of simulate_batch (via run_plan and its executor)
            )

    def error(self, result) -> SweepWriteError:
        """The error that ends a sweep whose directory failed (``failure``), carrying
        ``result``, the [``BatchResult``][ambient.BatchResult] computed in memory."""
        d, e = self.directory, self.failure
        keep = (
            "Nothing is lost: every trajectory was computed in memory, and this error's "
            "`.result` holds the BatchResult (`except ambient.SweepWriteError as e: result = "
            "e.result`). To have the sweep on disk, rerun it with a directory that can be "
            "written: it resumes from the chunks there."
        )
        if not os.path.lexists(d):
            return SweepVanishedError(
                f"The sweep directory {d} vanished (it was deleted) while the sweep ran, so "
                f"its chunks are not on disk. {keep}",
                directory=d,
                result=result,
            )
        if not d.is_dir():
            why = "was replaced by a file"
        elif isinstance(e, FileNotFoundError):
            why = f"lost its files ({e.filename} is missing)"
        elif isinstance(e, PermissionError):
            why = f"became read-only ({e.strerror})"
        else:
            why = f"could not be written ({e.strerror or e})" if e is not None else "failed"
        err = SweepWriteError(
            f"The sweep directory {d} {why} while the sweep ran, so its chunks are not all on "
            f"disk. {keep}",
            directory=d,
            result=result,
        )
        err.errno = getattr(e, "errno", None)
        return err

    def _write_manifest(self) -> None:
        manifest = {
            "format": FORMAT,
            "params": self.params,
            "fingerprint_scope": FINGERPRINT_SCOPE,
            "not_fingerprinted": self.notes,
            "chunks": self.table,
        }
        text = json.dumps(manifest, indent=1).encode()
        atomic_write(self.path, lambda f: f.write(text))
        self._pending = 0


def load_chunks(directory: Path, n_chunks: int) -> dict[int, dict[str, np.ndarray]]:
    """The verified chunks of the finished sweep in ``directory`` (see
    [``load_batch``][ambient.load_batch])."""
    manifest = read_manifest(directory / MANIFEST)
    table = manifest["chunks"]
    n, size = manifest["params"]["n_trajectories"], manifest["params"]["chunk_size"]
    out = {}
    for i in range(n_chunks):
        path = directory / Store.chunk_name(i)
        if path.exists():
            rows = (i * size, min((i + 1) * size, n))
            try:
                out[i] = verify_chunk(path, table.get(path.name), rows)
            except SweepFileError as e:
                raise SweepFileError(
                    f"{e}. Rerun the sweep with the same arguments to recompute it."
                ) from None
    return out
