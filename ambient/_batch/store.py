"""A sweep directory: ``manifest.json``, one ``.npz`` per finished chunk, and a lock.

The manifest records the sweep's parameters (compared on resume), and for every chunk file
its row range and SHA-256; a chunk whose file does not match its entry is never used (it is
recomputed on resume and refused by [``ambient.load_batch``][]). Every file is written
through a temporary file and ``os.replace``, so a reader never sees a partial one. A lock
file (``.lock``, ``flock``) keeps two sweeps from working in one directory at once: the second
waits, then resumes from the first one's chunks.
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import hashlib
import io
import json
import os
import tempfile
import types
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from .._errors import (
    AmbientWarning,
    SweepFileError,
    SweepMismatchError,
    SweepNotFoundError,
    SweepVanishedError,
    SweepWriteError,
)
from .._files import output_error

try:  # POSIX; elsewhere sweeps run without a lock
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]

MANIFEST = "manifest.json"
LOCK = ".lock"
FORMAT = "ambient-sweep/3"
#: Older formats this version reads: their chunk files are upgraded as they load
#: (``upgrade_chunk``). Version 2 stored statuses as codes and ``t_diverged``.
READS = (FORMAT, "ambient-sweep/2")
#: What the resume fingerprint of a system or controller covers, recorded in the manifest.
FINGERPRINT_SCOPE = (
    "array values, numbers, strings and structure of the system and controller (static "
    "fields included); for every function reached (fields, closures, methods of classes "
    "defined outside ambient, jax, numpy, equinox and diffrax): its code, constants, "
    "defaults, closed-over values and the module globals it names, followed into functions, "
    "numbers, strings, arrays, tuples, lists and dicts. Not covered: attributes of imported "
    "modules (physics.G), the state of other objects, files and environment variables; give "
    "those as metadata= so a change is noticed on resume."
)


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
        self._lock = _Lock(directory / LOCK)
        try:
            self.params = params
            self.notes = list(notes or [])
            if self.path.exists():
                old = read_manifest(self.path)
                _compare(self.path, old, params)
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
            _atomic_write(self.directory / name, lambda f: f.write(data))
            self.written.append(name)
            self.table[name] = {"rows": [int(rows[0]), int(rows[1])], "sha256": _sha256(data)}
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
        _atomic_write(self.path, lambda f: f.write(text))
        self._pending = 0


class _Lock:
    """An exclusive ``flock`` on ``path``, which exists only while a sweep holds it; waits
    (with a warning) while another sweep holds it. The kernel releases it when the process
    ends, however it ends; a file left by a killed sweep is simply locked again."""

    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = None
        self.held = False
        if fcntl is None:
            return
        warned = False
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError:  # a read-only directory: nothing will be written, so no lock
                return
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if not warned:
                    holder = _read_text(path).strip() or "unknown"
                    warnings.warn(
                        f"{path.parent} is in use by another sweep (pid {holder}); waiting "
                        "for it to finish, then resuming from its chunks.",
                        AmbientWarning,
                        stacklevel=5,
                    )
                    warned = True
                fcntl.flock(fd, fcntl.LOCK_EX)
            # The holder removes the file as it releases it; a lock on a removed file is
            # worth nothing, so take the lock again on the file now at path.
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self.fd, self.held = fd, True
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:
            pass

    def release(self) -> None:
        if self.fd is not None and fcntl is not None:
            try:
                self.path.unlink(missing_ok=True)
            except OSError:  # the directory is gone or was replaced: nothing to remove
                pass
            finally:
                fcntl.flock(self.fd, fcntl.LOCK_UN)
                os.close(self.fd)
                self.fd, self.held = None, False


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""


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
    if _sha256(data) != entry["sha256"]:
        raise SweepFileError(
            f"{path} fails its checksum (SHA-256 {_sha256(data)[:12]}..., the manifest "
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


def _compare(path: Path, old: dict, params: dict) -> None:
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


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _atomic_write(path: Path, write: Callable) -> None:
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


def digest(arr) -> str:
    arr = np.ascontiguousarray(np.asarray(arr))
    h = hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())
    return h.hexdigest()[:16]


def fingerprint(obj, notes: list[str] | None = None, where: str = "") -> str:
    """A stable digest (the same in every process) of a system, a controller or any value:
    see ``FINGERPRINT_SCOPE`` for what it covers. Parts it cannot see into are appended
    to ``notes`` as ``"where: why"``."""
    h = hashlib.sha256()
    _Feeder(h, notes if notes is not None else [], where or type(obj).__name__).feed(obj, 0)
    return h.hexdigest()[:16]


# Classes from these packages are fingerprinted by name: their code is the library's.
_LIBRARIES = ("ambient", "jax", "jaxlib", "numpy", "equinox", "diffrax", "builtins", "lineax",
              "optimistix", "functools", "collections", "typing", "abc")  # fmt: skip


def _is_library(module: str | None) -> bool:
    return (module or "").split(".")[0] in _LIBRARIES


class _Feeder:
    def __init__(self, h, notes: list[str], root: str):
        self.h, self.notes, self.root = h, notes, root
        self.seen: set[int] = set()

    def put(self, *parts) -> None:
        for p in parts:
            self.h.update(str(p).encode())
            self.h.update(b"\x00")

    def feed(self, obj, depth: int, where: str = "") -> None:
        where = where or self.root
        if depth > 30:
            self.put("<deep>")
            return
        if obj is None or isinstance(obj, bool | int | float | complex | str | bytes):
            self.put(type(obj).__name__, repr(obj))
            return
        if isinstance(obj, np.ndarray | jax.Array | np.generic):
            self.put("array", digest(obj))
            return
        if isinstance(obj, types.ModuleType):
            self.put("module", obj.__name__)
            return
        if isinstance(obj, types.BuiltinFunctionType | np.ufunc):
            self.put("builtin", getattr(obj, "__module__", ""), getattr(obj, "__name__", ""))
            return
        if id(obj) in self.seen:
            self.put("<seen>", type(obj).__qualname__)
            return
        self.seen.add(id(obj))
        if isinstance(obj, types.FunctionType):
            self._function(obj, depth, where)
        elif isinstance(obj, types.MethodType):
            self.feed(obj.__func__, depth + 1, where)
            self.feed(obj.__self__, depth + 1, where)
        elif isinstance(obj, functools.partial | jax.tree_util.Partial):
            self.put("partial")
            self.feed(obj.func, depth + 1, where)
            self.feed(tuple(obj.args), depth + 1, where)
            self.feed(dict(obj.keywords), depth + 1, where)
        elif isinstance(obj, type):
            self._type(obj, depth, where)
        elif isinstance(obj, dict):
            self.put("dict", len(obj))
            for k in sorted(obj, key=repr):
                self.put(repr(k))
                self.feed(obj[k], depth + 1, f"{where}[{k!r}]")
        elif isinstance(obj, list | tuple):
            self.put(type(obj).__name__, len(obj))
            for i, v in enumerate(obj):
                self.feed(v, depth + 1, f"{where}[{i}]")
        elif dataclasses.is_dataclass(obj):  # equinox modules, layouts, ...
            self._type(type(obj), depth, where)
            for f in dataclasses.fields(obj):
                self.put(f.name)
                self.feed(getattr(obj, f.name, None), depth + 1, f"{where}.{f.name}")
        elif hasattr(obj, "__wrapped__"):  # jax.jit and functools.wraps wrappers
            self.put("wrapped")
            self.feed(obj.__wrapped__, depth + 1, where)
        else:
            leaves, treedef = jax.tree_util.tree_flatten(obj)
            if len(leaves) == 1 and leaves[0] is obj:  # opaque: only its type is known
                self._type(type(obj), depth, where)
                self.notes.append(f"{where}: a {type(obj).__qualname__} (only its type)")
            else:
                self.put("pytree", type(obj).__qualname__, len(leaves))
                for i, leaf in enumerate(leaves):
                    self.feed(leaf, depth + 1, f"{where}<{i}>")

    def _type(self, cls: type, depth: int, where: str) -> None:
        self.put("type", cls.__module__, cls.__qualname__)
        if _is_library(cls.__module__):
            return
        for klass in cls.__mro__:  # the user's classes: their methods' code
            if _is_library(klass.__module__):
                continue
            for name in sorted(vars(klass)):
                value = vars(klass)[name]
                fn = getattr(value, "fget", None) or getattr(value, "__func__", None) or value
                if isinstance(fn, types.FunctionType):
                    self.put(name)
                    self.feed(fn, depth + 1, f"{where}.{name}")

    def _function(self, fn: types.FunctionType, depth: int, where: str) -> None:
        code = fn.__code__
        self.put("fn", fn.__module__, fn.__qualname__)
        self._code(code)
        self.feed(fn.__defaults__, depth + 1, where)
        self.feed(fn.__kwdefaults__, depth + 1, where)
        for cell in fn.__closure__ or ():
            try:
                value = cell.cell_contents
            except ValueError:  # an empty cell
                continue
            self.feed(value, depth + 1, where)
        if _is_library(fn.__module__):
            return  # the library's own functions: code and closures suffice
        g = fn.__globals__
        for name in sorted(_global_names(code)):
            if name in g:
                self.put("global", name)
                self.feed(g[name], depth + 1, f"{where} (global {name})")

    def _code(self, code: types.CodeType) -> None:
        self.put(code.co_code.hex(), code.co_names)
        for const in code.co_consts:
            if isinstance(const, types.CodeType):
                self._code(const)
            else:
                self.put(repr(const))


def _global_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names
