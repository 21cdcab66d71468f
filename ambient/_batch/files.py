"""A sweep's files on disk: the manifest (read, checked, compared on resume) and the chunk
files (verified against their checksums, older formats upgraded as they load), each written
atomically."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._errors import SweepFileError, SweepMismatchError, SweepNotFoundError

MANIFEST = "manifest.json"


FORMAT = "ambient-sweep/3"


#: Older formats this version reads: their chunk files are upgraded as they load
#: (``upgrade_chunk``). Version 2 stored statuses as codes and ``t_diverged``.
READS = (FORMAT, "ambient-sweep/2")


def read_manifest(path: Path) -> dict:
    """The manifest at ``path``, checked for the keys and types a sweep needs.

    **Raises:** [``SweepFileError``][ambient.SweepFileError] naming ``path`` when it is not valid
    JSON, not an object, of another format, or lacks ``params``/``chunks``.
    """
    fix = "Delete it (and its chunks) to start over, or use another directory."
    try:
        data = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SweepFileError(f"{path} is not valid JSON ({e}). {fix}") from None
    except OSError as e:  # a directory in its place, unreadable, or gone since it was seen
        kind = SweepNotFoundError if isinstance(e, FileNotFoundError) else SweepFileError
        raise kind(f"{path} cannot be read ({e.strerror or e}). {fix}") from None
    if not isinstance(data, dict):
        raise SweepFileError(
            f"{path} holds a JSON {type(data).__name__}, not a sweep manifest (an object). {fix}"
        )
    if data.get("format") not in READS:
        raise SweepFileError(
            f"{path} has format {data.get('format')!r}, but this version of ambient reads "
            f"{' and '.join(repr(f) for f in READS)}. {fix}"
        )
    params, chunks = data.get("params"), data.get("chunks", {})
    if not isinstance(params, dict) or not isinstance(chunks, dict):
        raise SweepFileError(f"{path} lacks the 'params' or 'chunks' table of a sweep. {fix}")
    for name, entry in chunks.items():
        ok = (
            isinstance(entry, dict)
            and isinstance(entry.get("sha256"), str)
            and isinstance(entry.get("rows"), list)
            and len(entry["rows"]) == 2
            and all(isinstance(r, int) for r in entry["rows"])
        )
        if not ok:
            raise SweepFileError(f"{path}: the entry of {name!r} is malformed: {entry!r}. {fix}")
    return data


def compare(path: Path, old: dict, params: dict) -> None:
    diffs = _diff(old["params"], params, "")
    if diffs:
        shown = "; ".join(diffs[:8]) + (f"; and {len(diffs) - 8} more" if len(diffs) > 8 else "")
        raise SweepMismatchError(
            f"{path} records a different sweep ({shown}). Use another directory, or delete "
            "this one to start over."
        )


def _diff(old, new, where: str) -> list[str]:
    """Every leaf that differs, as ``"key.sub: OLD there, NEW now"`` with both values in
    full (a long list is shown by its first differing entry)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            path = f"{where}.{k}" if where else str(k)
            if k not in old:
                out.append(f"{path}: absent there, {json.dumps(new[k])} now")
            elif k not in new:
                out.append(f"{path}: {json.dumps(old[k])} there, absent now")
            else:
                out += _diff(old[k], new[k], path)
        return out
    if old == new:
        return []
    if isinstance(old, list) and isinstance(new, list) and (len(old) > 8 or len(new) > 8):
        if len(old) != len(new):
            return [f"{where}: {len(old)} values there, {len(new)} now"]
        i = next(j for j, (a, b) in enumerate(zip(old, new, strict=True)) if a != b)
        return [f"{where}[{i}]: {json.dumps(old[i])} there, {json.dumps(new[i])} now"]
    return [f"{where}: {json.dumps(old)} there, {json.dumps(new)} now"]


#: Every chunk file holds at least these arrays, each with one row per trajectory.
CHUNK_KEYS = ("x0", "x_final", "status", "t_converged", "t_failure", "final_error", "max_drift")


#: Format 2's batch status codes, by code.
_V2_STATUS = ("converged", "not_converged", "diverged", "non_finite", "max_steps", "left_manifold")


def upgrade_chunk(path: Path, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A chunk of format ``ambient-sweep/2`` (integer status codes, ``t_diverged``) in this
    format (status names, ``t_failure``); a chunk of this format unchanged.

    **Raises:** [``SweepFileError``][ambient.SweepFileError] naming the file and the format
    when its statuses are neither names nor format 2's codes.
    """
    status = arrays.get("status")
    if status is None or status.dtype.kind == "U":
        return arrays
    codes = np.asarray(status)
    if (
        codes.dtype.kind not in "iu"
        or codes.size
        and not (codes.min() >= 0 and codes.max() < len(_V2_STATUS))
    ):
        raise SweepFileError(
            f"{path} holds status values of dtype {codes.dtype} that are neither names "
            f"(format {FORMAT!r}) nor the codes 0-5 of format 'ambient-sweep/2'"
        )
    out = dict(arrays)
    out["status"] = np.array(_V2_STATUS)[codes.astype(np.intp)]
    if "t_diverged" in out:
        out["t_failure"] = out.pop("t_diverged")
    return out


def verify_chunk(path: Path, entry: dict | None, rows: tuple[int, int]) -> dict[str, np.ndarray]:
    """Load the chunk file ``path`` after checking it against its manifest ``entry``.

    **Raises:** [``SweepFileError``][ambient.SweepFileError] naming the file when it has no entry,
    its SHA-256 or row range differ from the entry, it cannot be read as ``.npz``, or it lacks
    arrays or rows.
    """
    lo, hi = rows
    if entry is None:
        raise SweepFileError(f"{path} has no checksum in the manifest")
    if list(entry["rows"]) != [lo, hi]:
        raise SweepFileError(
            f"{path} is recorded for rows {entry['rows'][0]}:{entry['rows'][1]}, but this "
            f"sweep needs rows {lo}:{hi} there"
        )
    try:
        data = path.read_bytes()
    except OSError as e:
        raise SweepFileError(f"{path} cannot be read ({e.strerror})") from None
    if sha256(data) != entry["sha256"]:
        raise SweepFileError(
            f"{path} fails its checksum (SHA-256 {sha256(data)[:12]}..., the manifest "
            f"records {entry['sha256'][:12]}...): it was changed, truncated or copied over"
        )
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        raise SweepFileError(f"{path} is not a readable .npz file ({e})") from None
    arrays = upgrade_chunk(path, arrays)
    missing = [k for k in CHUNK_KEYS if k not in arrays]
    short = [k for k, v in arrays.items() if v.ndim == 0 or v.shape[0] != hi - lo]
    if missing or short:
        raise SweepFileError(
            f"{path} lacks arrays {missing} or has the wrong number of rows in {short} "
            f"(rows {lo}:{hi} need {hi - lo})"
        )
    return arrays


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def atomic_write(path: Path, write: Callable) -> None:
    """Write through a temporary file in the same directory, then ``os.replace`` it, so a
    reader never sees a partial file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
