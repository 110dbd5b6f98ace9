"""The engine's LAPACK calls (eigen, Cholesky, LU solves), which a parameter grid on CPU
devices runs one matrix at a time (docs/scale.md, "What runs where").

jaxlib's CPU kernels spread a vmapped batch of matrices over the process's one intra-op
thread pool and wait for their own tasks; two CPU devices doing so at once can take every
thread and wait for ever. Inside ``one_at_a_time()`` each call, vmapped, becomes a loop of
single-matrix calls (``jax.custom_batching.sequential_vmap``), which run inline. Everything
around the calls stays vectorised, and a grid traces the same program per chunk on one device
or on many, so that their results agree bit for bit. The choice is made when a function is
traced: outside the context the calls are jnp's own, differentiable as usual (a loop of
single-matrix calls has no reverse mode, and a grid takes no gradients).
"""

from __future__ import annotations

import contextlib
import contextvars

import jax
import jax.numpy as jnp

_ONE_AT_A_TIME = contextvars.ContextVar("one_at_a_time", default=False)


@contextlib.contextmanager
def one_at_a_time():
    """Functions traced inside run each LAPACK call of a vmapped batch one matrix at a time."""
    token = _ONE_AT_A_TIME.set(True)
    try:
        yield
    finally:
        _ONE_AT_A_TIME.reset(token)


def looping() -> bool:
    """Whether functions traced now loop their LAPACK calls (inside ``one_at_a_time``)."""
    return _ONE_AT_A_TIME.get()


def _looped(f):
    """``f``, which a vmap runs as a loop of single calls."""
    looped = jax.custom_batching.custom_vmap(f)

    @looped.def_vmap
    def _(size, batched, *args):
        args = jax.tree.map(lambda a, b: a if b else jnp.broadcast_to(a, (size, *a.shape)),
                            tuple(args), tuple(batched))
        out = jax.lax.map(lambda xs: f(*xs), args)
        return out, jax.tree.map(lambda _: True, out)

    return looped


def _call(f, *args):
    if not _ONE_AT_A_TIME.get():
        return f(*args)
    # custom_vmap has no derivative rules of its own: the forward-mode derivative (Newton's
    # Jacobian-vector products) is the plain one, looped in turn
    call = jax.custom_jvp(_looped(f))
    call.defjvp(lambda primals, tangents: _looped(lambda p, t: jax.jvp(f, p, t))(primals, tangents))
    return call(*args)


def _constant(f, a):
    """``f(a)``, not differentiated (the engine's non-symmetric eigenproblems are of values
    held constant: docs/theory.md §13.2, §13.4)."""
    a = jax.lax.stop_gradient(a)
    return _looped(f)(a) if _ONE_AT_A_TIME.get() else f(a)


def eig(a):
    return _constant(jnp.linalg.eig, a)


def eigvals(a):
    return _constant(jnp.linalg.eigvals, a)


def eigh(a):
    return _call(lambda a: jnp.linalg.eigh(a), a)


def cholesky(a):
    return _call(jnp.linalg.cholesky, a)


def solve(a, b):
    return _call(jnp.linalg.solve, a, b)


def inv(a):
    return _call(jnp.linalg.inv, a)
