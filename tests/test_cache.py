"""JAX's persistent compilation cache: a second process reuses the first one's programs, and
the cache changes nothing but time. The process boundary is the subject, so these tests start
fresh interpreters."""

from __future__ import annotations

import importlib
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import ambient
from ambient import _cache

cli_main = importlib.import_module("ambient.cli.main")

# One short closed loop of the paper's Fig. 1 set-up (the README's example, 1 s).
CLOSED_LOOP = """
import jax.numpy as jnp
import numpy as np
import ambient

rb = ambient.rigid_body
system = rb.RigidBody(k_e=1.0)
controller = rb.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), K_P=4.0, K_D=2.0)
x0 = rb.pack_state(ambient.so3.exp(jnp.array([0.0, 2.0, 0.0])), jnp.array([0.0, 1.0, 1.0]))
ts = np.linspace(0.0, 1.0, 11)
final = ambient.simulate(system, controller, x0, ts, solver=ambient.RK4(), dt=0.01).xs[-1]
"""

# In a fresh interpreter: the cache on (or not), the closed loop, then its final state and the
# cache's hit and miss counts (JAX's monitoring events) as JSON.
PROGRAM = (
    """
import json, sys
import jax
import ambient

events = []
jax.monitoring.register_event_listener(lambda name, **kw: events.append(name))
if sys.argv[1] != "off":
    ambient.enable_compilation_cache(sys.argv[1])
"""
    + CLOSED_LOOP
    + """
print(json.dumps({
    "x": np.asarray(final).tolist(),
    "hits": sum(e.endswith("/cache_hits") for e in events),
    "misses": sum(e.endswith("/cache_misses") for e in events),
    "dir": str(ambient.compilation_cache_dir()),
}))
"""
)


def _run(arg: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("AMBIENT_")}
    out = subprocess.run(
        [sys.executable, "-c", PROGRAM, arg], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # two fresh interpreters
def test_a_second_process_reuses_the_cache_and_the_cache_changes_no_result(tmp_path):
    cache = tmp_path / "cache"
    first, second = _run(str(cache)), _run(str(cache))
    off = _run("off")  # no persistent cache (this process may have the test run's)
    assert first["misses"] > 0 and first["hits"] == 0
    assert any(cache.iterdir()), "the first process wrote no cache entry"
    assert second["hits"] >= first["misses"] and second["misses"] == 0
    assert first["dir"] == second["dir"] == str(cache) and off["dir"] == "None"
    assert first["x"] == second["x"] == off["x"]  # bit for bit, as JSON floats round-trip


def test_default_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(_cache.CACHE_DIR_VARIABLE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert ambient.default_cache_dir().parent == tmp_path / "ambient"
    assert ambient.default_cache_dir().name.startswith("jax-")
    monkeypatch.setenv(_cache.CACHE_DIR_VARIABLE, str(tmp_path / "mine"))
    assert ambient.default_cache_dir() == tmp_path / "mine"


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"min_compile_time": -1.0}, ambient.ArgumentError, "min_compile_time.*-1.0"),
        ({"min_compile_time": float("nan")}, ambient.ArgumentError, "min_compile_time.*nan"),
        ({"min_compile_time": True}, ambient.ArgumentTypeError, "min_compile_time"),
        ({"directory": 3}, ambient.ArgumentTypeError, "directory.*int"),
    ],
)
def test_bad_arguments_are_refused_before_jax_is_touched(kwargs, error, match):
    before = ambient.compilation_cache_dir()
    with pytest.raises(error, match=match):
        ambient.enable_compilation_cache(**kwargs)
    assert ambient.compilation_cache_dir() == before


def test_an_unwritable_folder_is_named(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ambient.ArgumentError, match="cannot create.*file"):
        ambient.enable_compilation_cache(blocker / "cache")


def test_the_program_turns_the_cache_on_unless_told_not_to(monkeypatch, capsys):
    calls: list[Path | None] = []
    monkeypatch.setattr(_cache, "enable_compilation_cache", lambda: calls.append(None))
    monkeypatch.setenv(_cache.CACHE_SWITCH_VARIABLE, "0")
    cli_main._enable_cache()
    assert calls == []
    monkeypatch.delenv(_cache.CACHE_SWITCH_VARIABLE)
    cli_main._enable_cache()
    assert calls == [None]

    def refuse():
        raise ambient.ArgumentError("cannot create the compilation cache folder '/x'")

    monkeypatch.setattr(_cache, "enable_compilation_cache", refuse)
    cli_main._enable_cache()  # a warning, not a failure
    assert "compilation cache off" in capsys.readouterr().err


# -- the cache is machine code: its folder must be private (issue 28.8) -----------------------


@pytest.fixture
def no_jax_config(monkeypatch):
    # enable_compilation_cache turns the cache on for the whole process; record it instead.
    calls: list[tuple] = []
    monkeypatch.setattr(_cache.jax.config, "update", lambda *a: calls.append(a))
    return calls


def test_a_fresh_folder_is_created_owner_only(tmp_path, no_jax_config):
    path = ambient.enable_compilation_cache(tmp_path / "a" / "cache")
    assert path == tmp_path / "a" / "cache"
    assert stat.S_IMODE(path.stat().st_mode) == 0o700
    assert ("jax_compilation_cache_dir", str(path)) in no_jax_config


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o702])
def test_a_folder_others_can_write_is_refused(tmp_path, no_jax_config, mode):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(mode)
    with pytest.raises(
        ambient.UnsafeCacheError, match=rf"shared.*can be written by others.*{mode:04o}"
    ):
        ambient.enable_compilation_cache(shared)
    assert no_jax_config == []
    assert isinstance(ambient.UnsafeCacheError("x"), ambient.ArgumentError)


@pytest.mark.skipif(os.name != "posix" or os.getuid() != 0, reason="chown needs root")
def test_a_folder_owned_by_someone_else_is_refused(tmp_path, no_jax_config):
    theirs = tmp_path / "theirs"
    theirs.mkdir(mode=0o700)
    os.chown(theirs, 12345, 12345)
    with pytest.raises(ambient.UnsafeCacheError, match=r"theirs.*owned by uid 12345"):
        ambient.enable_compilation_cache(theirs)
    assert no_jax_config == []


def test_the_program_warns_and_runs_uncached_in_a_world_writable_folder(
    tmp_path, monkeypatch, capsys, no_jax_config
):
    shared = tmp_path / "xdg"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.delenv(_cache.CACHE_SWITCH_VARIABLE, raising=False)
    monkeypatch.setenv(_cache.CACHE_DIR_VARIABLE, str(shared))
    cli_main._enable_cache()  # a warning, not a failure
    assert "compilation cache off" in capsys.readouterr().err
    assert no_jax_config == []
