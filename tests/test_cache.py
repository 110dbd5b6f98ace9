"""The persistent compilation cache (gearjax/_cache.py): its folder follows the environment as
documented, `GEARJAX_CACHE=off` and a user's own JAX cache are respected, an unusable folder
costs one line and no failure, and a second process loads what the first one wrote."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gearjax import _cache

# ------------------------------------------------------------------------ the folder (no JAX)


@pytest.fixture
def home(tmp_path, monkeypatch):
    """A home folder of the test's own (Path.home() reads HOME on POSIX)."""
    monkeypatch.setenv("HOME", str(tmp_path))
    return tmp_path


@pytest.mark.skipif(os.name != "posix", reason="Path.home() follows HOME on POSIX only")
@pytest.mark.parametrize("platform, environ, expected", [
    ("linux", {}, ".cache/gearjax/jax"),
    ("linux", {"XDG_CACHE_HOME": "/xdg"}, "/xdg/gearjax/jax"),
    ("linux", {"XDG_CACHE_HOME": "relative"}, ".cache/gearjax/jax"),  # the XDG spec: ignored
    ("linux", {"XDG_CACHE_HOME": ""}, ".cache/gearjax/jax"),
    ("darwin", {"XDG_CACHE_HOME": "/xdg"}, "Library/Caches/gearjax/jax"),
    ("win32", {"LOCALAPPDATA": "/appdata"}, "/appdata/gearjax/cache/jax"),
    ("win32", {}, "AppData/Local/gearjax/cache/jax"),
])
def test_default_folder_follows_the_platform(home, platform, environ, expected):
    assert _cache.cache_dir(environ, platform) == home / expected


@pytest.mark.parametrize("value", ["off", "OFF", " Off ", "0", "no", "false", "None", ""])
def test_gearjax_cache_off(value):
    assert _cache.cache_dir({_cache.ENV: value, "XDG_CACHE_HOME": "/xdg"}, "linux") is None


def test_gearjax_cache_moves_it(home, tmp_path, monkeypatch):
    environ = {"XDG_CACHE_HOME": "/xdg"}
    assert _cache.cache_dir({**environ, _cache.ENV: "/elsewhere/jax"}, "linux") == Path("/elsewhere/jax")
    assert _cache.cache_dir({**environ, _cache.ENV: "~/c"}, "darwin") == home / "c"
    monkeypatch.chdir(tmp_path)
    assert _cache.cache_dir({_cache.ENV: "rel"}, "linux") == tmp_path / "rel"  # absolute


def test_unusable_folder_is_one_line_not_a_failure(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert not _cache.usable(blocker / "jax")  # below a file: cannot be created, even as root
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gearjax: no compilation cache:"), err
    assert _cache.usable(tmp_path / "new" / "jax") and (tmp_path / "new" / "jax").is_dir()


def _entries(folder: Path, days_ago: dict[str, float]) -> None:
    """The cache's own entries and a file of the user's in ``folder``, each last used
    ``days_ago`` days ago (access and modification times)."""
    (folder / "traced").mkdir(parents=True)
    for name, age in days_ago.items():
        path = folder / name
        path.write_bytes(b"x" * (100 + len(name)))
        stamp = time.time() - 86400.0 * age
        os.utime(path, (stamp, stamp))


CACHE_FILES = {"jit_f-aa-cache": 40, "jit_f-aa-atime": 40, "jit_g-bb-cache": 0.5,
               "traced/cc.exported": 10, "traced/dd.plain": 0.1}
USER_FILES = {"notes.txt": 400, "traced/.cc.exported.1f2e": 400}  # its own, a writer's temporary


def test_usage_counts_and_clear_removes_only_the_caches_entries(tmp_path):
    _entries(tmp_path, {**CACHE_FILES, **USER_FILES})
    size = {name: (tmp_path / name).stat().st_size for name in CACHE_FILES}
    found = _cache.usage(tmp_path)
    assert found == {"folder": str(tmp_path),
                     "compiled": {"files": 3, "bytes": sum(v for k, v in size.items() if "/" not in k)},
                     "traced": {"files": 2, "bytes": sum(v for k, v in size.items() if "/" in k)}}
    # last used more than a day ago: two compiled entries and the traced program, not the rest
    old = ("jit_f-aa-cache", "jit_f-aa-atime", "traced/cc.exported")
    assert _cache.clear(tmp_path, older_than_days=1) == {
        "files": 3, "bytes": sum(size[name] for name in old)}
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file()) == sorted(
        [name for name in {**CACHE_FILES, **USER_FILES} if name not in old])
    assert _cache.clear(tmp_path) == {"files": 2, "bytes": size["jit_g-bb-cache"] + size["traced/dd.plain"]}
    assert all((tmp_path / name).exists() for name in USER_FILES)
    assert _cache.usage(tmp_path)["compiled"] == {"files": 0, "bytes": 0}
    with pytest.raises(ValueError, match=r"older_than_days = -1; valid range: >= 0"):
        _cache.clear(tmp_path, older_than_days=-1)


# ------------------------------------------------------------------------ in fresh processes

# Counts JAX's own cache events while a small jitted function compiles and runs.
PROBE = """
import json, sys
import jax, jax.numpy as jnp
from jax import monitoring
import gearjax
events = []
monitoring.register_event_listener(lambda name, **kwargs: events.append(name))
jax.jit(lambda x: jnp.sin(x) @ x.T + 1.0)(jnp.ones((3, 3))).block_until_ready()
print(json.dumps({
    "dir": jax.config.jax_compilation_cache_dir,
    "min_compile_time": jax.config.jax_persistent_cache_min_compile_time_secs,
    "min_entry_size": jax.config.jax_persistent_cache_min_entry_size_bytes,
    "hits": events.count("/jax/compilation_cache/cache_hits"),
    "writes": events.count("/jax/compilation_cache/cache_misses"),
}))
"""


def run_python(code: str, **env: str) -> dict:
    """Run `code` in a fresh Python with `env` over an environment free of JAX's cache
    variables (tests/conftest.py sets them for the suite's own cache); its printed JSON."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE",
                                                                      "JAX_PERSISTENT_CACHE",
                                                                      "GEARJAX_CACHE"))}
    done = subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_second_process_loads_the_first_ones_programs(tmp_path):
    folder = tmp_path / "jax"
    # The tiny function compiles in milliseconds, and gearjax keeps every program.
    env = {_cache.ENV: str(folder)}
    first = run_python(PROBE, **env)
    assert first["dir"] == str(folder) and first["min_compile_time"] == 0
    assert first["min_entry_size"] == -1
    assert first["hits"] == 0 and first["writes"] >= 1
    assert len(list(folder.glob("*-cache"))) >= first["writes"]
    second = run_python(PROBE, **env)
    assert second["hits"] == first["writes"] and second["writes"] == 0
    # A threshold the user set through JAX's variable stays: then the tiny function is not kept.
    own = run_python(PROBE, **env, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="30")
    assert own["min_compile_time"] == 30 and own["writes"] == 0


def test_off_and_the_users_own_cache_are_respected(tmp_path):
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    code = f"""
import json, jax, gearjax
from gearjax import _cache
off = jax.config.jax_compilation_cache_dir
jax.config.update("jax_compilation_cache_dir", {str(theirs)!r})
kept = _cache.enable({{"GEARJAX_CACHE": {str(ours)!r}}})
print(json.dumps({{"off": off, "kept": kept, "dir": jax.config.jax_compilation_cache_dir,
                  "min_compile_time": jax.config.jax_persistent_cache_min_compile_time_secs}}))
"""
    out = run_python(code, GEARJAX_CACHE="off")
    assert out["off"] is None  # GEARJAX_CACHE=off at import: no cache
    assert out["kept"] is None and out["dir"] == str(theirs)  # the user's folder stays
    assert out["min_compile_time"] == 1.0  # JAX's default: gearjax set nothing
    assert not ours.exists()


def test_a_start_imports_only_what_every_command_needs():
    """A second run's time is mostly its start: the time engine's diffrax and fit's and
    optimise's optax are imported by those alone (each adds tenths of a second)."""
    code = ("import json, sys, gearjax, gearjax._cli\n"
            "print(json.dumps(sorted(m for m in ('diffrax', 'optax', 'lineax', 'optimistix',"
            " 'matplotlib', 'xarray', 'zarr') if m in sys.modules)))")
    assert run_python(code) == []


def test_the_time_engines_solver_names_are_its_classes():
    from gearjax import _integrate, _simulate

    assert tuple(_integrate.SOLVERS) == _simulate.SOLVERS


def test_the_cache_command_reports_and_clears_the_folder(tmp_path):
    folder = tmp_path / "jax"
    _entries(folder, {**CACHE_FILES, **USER_FILES})
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE",
                                                                     "GEARJAX_CACHE"))}

    def cache(*argv, value=str(folder)):
        done = subprocess.run([sys.executable, "-m", "gearjax", "cache", *argv], capture_output=True,
                              text=True, env={**env, _cache.ENV: value}, timeout=120)
        return done.returncode, done.stdout, done.stderr

    status, out, _ = cache("--json")
    assert status == 0 and json.loads(out) == _cache.usage(folder)
    status, out, _ = cache("--clear", "--older-than", "1", "--json")
    assert status == 0 and json.loads(out)["removed"]["files"] == 3
    status, out, _ = cache("--clear")
    assert status == 0 and out.splitlines()[0].startswith("removed 2 files")
    assert "compiled programs: 0 files" in out and sorted(p.name for p in folder.rglob("*")) == [
        ".cc.exported.1f2e", "notes.txt", "traced"]
    status, out, _ = cache("--json", value="off")
    assert status == 0 and json.loads(out)["folder"] is None
    assert json.loads(out)["note"] == "no gearjax cache: GEARJAX_CACHE='off' turns it off"
    status, _, err = cache("--older-than", "2")
    assert status == 2 and "--older-than selects what --clear removes" in err
    status, _, err = cache("--clear", "--older-than", "-2")
    assert status == 2 and "-2 is out of range; valid range: >= 0 days" in err


# Counts the JAX programs a process lowers while it reads every built-in case.
READ = """
import json
from jax import monitoring
lowered = []
monitoring.register_event_duration_secs_listener(
    lambda name, seconds, **kwargs: lowered.append(name)
    if name == "/jax/core/compile/jaxpr_to_mlir_module_duration" else None)
import gearjax as gj
before = len(lowered)
for case in gj.list_cases():
    gj.load_model(case)
print(json.dumps({"cases": len(gj.list_cases()), "lowered": len(lowered) - before}))
"""


def test_reading_a_model_runs_no_jax_program():
    """A model's reading and checks are NumPy on its concrete values (``_validation.namespace``):
    an eager JAX operation costs its first use in every process a lowering and a compile
    (~10 ms each: 73 of them, 0.6 s, in a second `campbell` run before)."""
    out = run_python(READ, GEARJAX_CACHE="off")
    assert out["cases"] >= 5 and out["lowered"] == 0
