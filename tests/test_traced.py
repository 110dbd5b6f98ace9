"""Traced programs on disk (gearjax._traced): a second process runs the program the first one
exported without tracing the function, with the same result to the last bit as a plain
``jax.jit``; anything the trace depends on changes the key; a damaged file is exported again."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
from gearjax import _cache, _traced
from gearjax import _linalg as linalg

# Counts how often the function is traced; prints its result bit for bit (as hex).
PROBE = """
import json, sys
import jax, jax.numpy as jnp
from gearjax import _traced
traces = []

def f(state, n, scale):
    traces.append(n)
    return {"y": jnp.linalg.eigh(state["a"] * scale)[0][:n], "z": state["b"].sum() * n}

g = _traced.jit(f, static_argnums=(1,))
a = jnp.arange(9.0).reshape(3, 3); a = a + a.T
out = g({"a": a, "b": jnp.ones(4)}, 2, 0.5)
plain = jax.jit(f, static_argnums=(1,))({"a": a, "b": jnp.ones(4)}, 2, 0.5)
print(json.dumps({"traces": len(traces), "y": [float(v).hex() for v in out["y"]],
                  "plain": [float(v).hex() for v in plain["y"]], "z": float(out["z"])}))
"""


def run_python(code: str, folder) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE",
                                                                     "JAX_PERSISTENT_CACHE"))}
    done = subprocess.run([sys.executable, "-c", code], env={**env, _cache.ENV: str(folder)},
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_a_second_process_runs_the_exported_program_untraced(tmp_path):
    first = run_python(PROBE, tmp_path)
    files = list((tmp_path / "traced").glob("*" + _traced.SUFFIX))
    # traced twice: once to export it, once by the plain jit beside it
    assert first["traces"] == 2 and len(files) == 1
    assert first["y"] == first["plain"] and first["z"] == 8.0
    second = run_python(PROBE, tmp_path)
    assert second["traces"] == 1  # the plain jit's own: the exported program ran untraced
    assert second["y"] == first["y"] == second["plain"]
    files[0].write_bytes(b"damaged")  # a killed run's half-written file: exported again
    third = run_python(PROBE, tmp_path)
    assert third["traces"] == 2 and third["y"] == first["y"]
    assert files[0].stat().st_size > 100


def test_the_key_follows_everything_the_trace_sees():
    system = gj.load_model("yu2017")
    tree = jax.tree.structure(system)
    shapes = [((), "float64")]

    def f(x):
        return x

    base = _traced.key(f, (1,), tree, shapes)
    assert base == _traced.key(f, (1,), tree, shapes)
    # a static field of the model: the pair's name
    renamed = dataclasses.replace(system.pairs[0], name="stage1")
    other = jax.tree.structure(eqx.tree_at(lambda s: s.pairs, system, (renamed,)))
    changed = [_traced.key(f, (2,), tree, shapes), _traced.key(f, (1,), other, shapes),
               _traced.key(f, (1,), tree, [((3,), "float64")]), _traced.key(f, (1,), tree, [((), "float32")])]
    with linalg.one_at_a_time():
        changed.append(_traced.key(f, (1,), tree, shapes))
    assert len({base, *changed}) == 1 + len(changed)


def test_calls_inside_a_trace_and_without_a_cache_are_the_plain_jit(monkeypatch, tmp_path):
    monkeypatch.setattr(_cache, "FOLDER", tmp_path)
    g = _traced.jit(lambda x, k: x * k, static_argnums=(1,))
    assert float(jax.jit(lambda x: g(x, 3))(2.0)) == 6.0  # a tracer: nothing exported
    assert float(jax.grad(lambda x: g(x, 3))(2.0)) == 3.0
    assert not (tmp_path / "traced").exists()
    np.testing.assert_array_equal(g(jnp.arange(3.0), 2), [0.0, 2.0, 4.0])
    assert len(list((tmp_path / "traced").iterdir())) == 1
    monkeypatch.setattr(_cache, "FOLDER", None)
    np.testing.assert_array_equal(g(jnp.arange(3.0), 5), [0.0, 5.0, 10.0])
    assert len(list((tmp_path / "traced").iterdir())) == 1


@pytest.mark.parametrize("method", ["harmonic"])
def test_a_sweep_through_the_exported_program_is_the_plain_one(monkeypatch, tmp_path, method):
    """The engine's own programs export (custom derivatives, LAPACK calls, while loops) and
    give the plain jit's numbers to the last bit."""
    system = gj.load_model("yu2017")
    rpm = [900.0, 1100.0]
    monkeypatch.setattr(_cache, "FOLDER", None)
    plain = gj.sweep(system, rpm, method=method, progress=False)
    monkeypatch.setattr(_cache, "FOLDER", tmp_path)
    exported = gj.sweep(system, rpm, method=method, progress=False)
    assert list((tmp_path / "traced").glob("*" + _traced.SUFFIX))
    for k, v in plain.stats.items():
        np.testing.assert_array_equal(exported.stats[k], v, err_msg=k)


def test_a_gradient_through_the_exported_program_is_the_plain_one(monkeypatch, tmp_path):
    """A sensitivity's reverse-mode program (the implicit gradient of the harmonic balance)
    exports and gives the plain jit's numbers to the last bit."""
    system = gj.load_model("yu2017")
    names = ("pair.profile_error_um", "bearing.driving-1.kyy_n_per_m")
    runs = []
    for folder in (None, tmp_path):
        monkeypatch.setattr(_cache, "FOLDER", folder)
        runs.append(gj.sensitivity(system, names, [1500.0], harmonics=8))
    assert list((tmp_path / "traced").glob("*" + _traced.SUFFIX))
    plain, exported = runs
    assert exported.value == plain.value and exported.gradient == plain.gradient


# A program with a host callback, which jax.export refuses (the time engine's solve has them).
CALLBACK = """
import json
import jax, jax.numpy as jnp, numpy as np
from gearjax import _traced
traces = []

def f(x):
    traces.append(1)
    return jax.pure_callback(lambda v: np.cos(v), jax.ShapeDtypeStruct(x.shape, x.dtype), x) * 2

y = _traced.jit(f)(jnp.arange(3.0))
print(json.dumps({"traces": len(traces), "y": [float(v) for v in y]}))
"""


def test_a_program_that_cannot_be_exported_is_tried_once(tmp_path):
    first = run_python(CALLBACK, tmp_path)
    assert first["traces"] == 2  # the failed export's trace, then the plain jit's
    assert not list((tmp_path / "traced").glob("*" + _traced.SUFFIX))
    assert len(list((tmp_path / "traced").glob("*" + _traced.PLAIN))) == 1
    second = run_python(CALLBACK, tmp_path)
    assert second["traces"] == 1 and second["y"] == first["y"] == list(2 * np.cos(np.arange(3.0)))
