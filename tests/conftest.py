"""Test-wide settings, applied before jax is imported by any test module."""

import os

# jax's CPU eigh calls OpenBLAS, whose spinning threads thrash on a small shared
# machine (4-30x slower campbell/eigh runs on 2 cores); one thread is faster there.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
