"""JAX's persistent compilation cache: compiled programs kept on disk between processes.

Compilation is most of the first call of a simulation or a sweep. With the cache on, a second
process that compiles the same program (same shapes, same code, same XLA flags and version)
loads it from disk instead. Tracing still runs in every process; only XLA's compilation is
saved. The ``ambient`` program turns the cache on for itself (``AMBIENT_CACHE=0`` turns that
off); library users call [``enable_compilation_cache``][ambient.enable_compilation_cache].
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import jax

from ._errors import ArgumentError, ArgumentTypeError, UnsafeCacheError

#: Environment variable naming the cache folder (overrides the per-user default).
CACHE_DIR_VARIABLE = "AMBIENT_CACHE_DIR"
#: Environment variable that turns the ``ambient`` program's cache off when ``"0"``.
CACHE_SWITCH_VARIABLE = "AMBIENT_CACHE"


def default_cache_dir() -> Path:
    """The per-user cache folder: ``$AMBIENT_CACHE_DIR`` if set, else
    ``$XDG_CACHE_HOME/ambient/jax-<version>`` (``~/.cache`` when ``XDG_CACHE_HOME`` is unset).

    The JAX version is in the name so that an upgrade starts a fresh folder instead of
    filling the old one with entries it can no longer read.
    """
    explicit = os.environ.get(CACHE_DIR_VARIABLE)
    if explicit:
        return Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ambient" / f"jax-{jax.__version__}"


def enable_compilation_cache(
    directory: str | os.PathLike | None = None,
    *,
    min_compile_time: float = 0.0,
) -> Path:
    """Keep JAX's compiled programs in ``directory`` and reuse them in later processes.

    The folder is not pruned: delete it (or part of it) to reclaim the space.

    Call it once, before the first compilation you want cached; it applies to every JAX
    computation of the process, and JAX offers no way to turn it off again in the same
    process (to run without it, don't call this; the ``ambient`` program reads
    ``AMBIENT_CACHE=0``). Results are bit-for-bit those of an uncached run; only the
    time of a first call changes.

    **Arguments:**

    - ``directory``: the cache folder, created if missing, readable and writable by its owner
      only (``0700``; default
      [``default_cache_dir()``][ambient.default_cache_dir]).
    - ``min_compile_time``: cache only programs whose compilation took at least this many
      seconds (``>= 0``; default ``0``, every program).

    **Returns:** the cache folder, as a ``Path``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a negative or non-finite
    ``min_compile_time`` or a folder that cannot be created;
    [``UnsafeCacheError``][ambient.UnsafeCacheError] for a folder that is group- or
    world-writable or owned by another user (JAX runs the machine code it finds there);
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for arguments of the wrong kind.
    """
    if directory is not None and not isinstance(directory, str | os.PathLike):
        raise ArgumentTypeError(
            f"directory must be a path (str or os.PathLike) or None, got "
            f"{type(directory).__name__}."
        )
    if isinstance(min_compile_time, bool) or not isinstance(min_compile_time, int | float):
        raise ArgumentTypeError(
            f"min_compile_time must be a number of seconds, got {min_compile_time!r}."
        )
    if not min_compile_time >= 0 or min_compile_time == float("inf"):
        raise ArgumentError(
            f"min_compile_time must be finite and >= 0 seconds, got {min_compile_time!r}."
        )
    path = private_folder(
        Path(directory).expanduser() if directory is not None else default_cache_dir()
    )
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def compilation_cache_dir() -> Path | None:
    """The folder JAX's persistent cache uses now, or ``None`` when it is off."""
    value = jax.config.values["jax_compilation_cache_dir"]
    return Path(value) if value and jax.config.values["jax_enable_compilation_cache"] else None


def private_folder(path: Path) -> Path:
    """``path``, created owner-only (``0700``) if missing, after checking that nobody but this
    user can write it.

    The persistent cache holds compiled executables that JAX loads and runs: a folder that
    another user can write (a world-writable ``/tmp`` path or ``XDG_CACHE_HOME``) lets them
    run code in this user's next process. Parent folders are not checked: someone who can
    replace one still cannot make a folder owned by this user, so a swapped folder fails
    the owner check here.

    **Raises:** [``UnsafeCacheError``][ambient.UnsafeCacheError] for a folder that is group-
    or world-writable or owned by another user; [``ArgumentError``][ambient.ArgumentError]
    for one that cannot be created.
    """
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = path.stat()
    except OSError as e:
        raise ArgumentError(
            f"cannot create the compilation cache folder {str(path)!r}: {e.strerror or e}. "
            f"Give a writable folder (or set {CACHE_DIR_VARIABLE})."
        ) from e
    if os.name != "posix":  # Windows: no POSIX owner and mode bits to check
        return path
    if info.st_uid != os.getuid():
        raise UnsafeCacheError(
            f"the compilation cache folder {str(path)!r} is owned by uid {info.st_uid}, not "
            f"by this user (uid {os.getuid()}); JAX would run the machine code its owner "
            f"puts there. Use a folder of your own (set {CACHE_DIR_VARIABLE})."
        )
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UnsafeCacheError(
            f"the compilation cache folder {str(path)!r} can be written by others (mode "
            f"{stat.S_IMODE(info.st_mode):04o}); JAX would run the machine code they put "
            f"there. Make it private (chmod 700 {str(path)!r}) or use another folder (set "
            f"{CACHE_DIR_VARIABLE})."
        )
    return path
