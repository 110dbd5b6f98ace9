"""Scale-out of parameter grids on JAX's own runtime (docs/scale.md): the local devices a grid
is sharded over, the processes of a distributed run (``jax.distributed``) and how they share
the chunks, and the chunk size that fits a device's memory.

Within a process a grid step runs one chunk on each local device at once, as a ``shard_map``
over a one-axis device mesh: each device runs its own batch, of the same shape on any device
count, so that the results do not depend on that count to the last bit, and each device's
adaptive while-loops stop on their own (a ``pmap`` or a sharded ``vmap`` would keep every
device stepping until the slowest run of all has finished). A device's batch is vmapped; on
CPU devices its LAPACK calls run one matrix at a time (``_grid._run_step`` says why), on one
device as on many.

Across processes nothing is exchanged but a few integers: every process derives the same list
of chunks from the same arguments, process 0 says which are still missing from the chunk
folder, and each process computes every ``count``-th of them, writing each into the shared
folder as it finishes. The folder is the result's only carrier, so a rerun on any number of
processes resumes from whatever was written.
"""

from __future__ import annotations

import contextlib
import os
import sys

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, PartitionSpec

from ._validation import ModelError

AXIS = "runs"
CPU_CHUNK = 16
"""The chunk on a CPU device: a CPU runs a vmapped batch one run after another, so a larger
chunk gains nothing and only coarsens what an interrupted grid keeps."""
MAX_CHUNK = 4096
"""The largest automatic chunk on an accelerator (a resumed grid loses at most one chunk per
device)."""
DEVICE_SHARE = 0.5
"""The part of an accelerator's memory a chunk may take (the rest: XLA's temporaries, whose
size the per-run estimate does not know, and the compiled program)."""


def initialize():
    """Join a distributed run (``gearjax sweep --distributed``) through ``jax.distributed``.

    Under Slurm (``srun``) or Open MPI (``mpirun``) JAX finds the coordinator, the process
    count and this process's index itself. Elsewhere they come from the environment:
    ``JAX_COORDINATOR_ADDRESS`` (HOST:PORT of process 0, read by JAX), ``JAX_NUM_PROCESSES``
    and ``JAX_PROCESS_ID`` (0 … count − 1). Must run before any computation.
    """
    count, index = os.environ.get("JAX_NUM_PROCESSES"), os.environ.get("JAX_PROCESS_ID")
    if (count is None) != (index is None):
        raise ModelError("set both JAX_NUM_PROCESSES and JAX_PROCESS_ID (or neither, under Slurm "
                         "or Open MPI)")
    options = {}
    if count is not None:
        n, i = _whole(count, "JAX_NUM_PROCESSES", 1), _whole(index, "JAX_PROCESS_ID", 0)
        if i >= n:
            raise ModelError(f"JAX_PROCESS_ID = {i}; valid range: 0 to JAX_NUM_PROCESSES - 1 = {n - 1}")
        if not os.environ.get("JAX_COORDINATOR_ADDRESS"):
            raise ModelError("JAX_NUM_PROCESSES is set but not JAX_COORDINATOR_ADDRESS: set it to "
                             "HOST:PORT of process 0 (127.0.0.1:PORT on one machine)")
        options = {"num_processes": n, "process_id": i}
    try:
        jax.distributed.initialize(**options)
    except (ValueError, RuntimeError) as err:
        raise ModelError(f"cannot join the distributed run: {err}") from None


def _whole(text: str, name: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < least:
        raise ModelError(f"{name} = {text!r}; valid range: integer >= {least}")
    return value


def local_devices(count: int | None = None) -> list:
    """The first ``count`` of this process's devices (None: all of them)."""
    devices = jax.local_devices()
    if count is None:
        return devices
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= len(devices):
        raise ModelError(f"devices = {count!r}; valid range: 1 to {len(devices)} (this process's "
                         f"{devices[0].platform.upper()} devices; XLA_FLAGS="
                         "--xla_force_host_platform_device_count=N makes N CPU devices)")
    return devices[:count]


def mesh(devices) -> Mesh:
    """A one-axis mesh (``AXIS``) over ``devices``: one chunk a device."""
    return Mesh(np.asarray(devices), (AXIS,))


def sharded(body, devices):
    """``body`` (a batch function of per-run arrays; its first argument, the design, shared by
    all) run on each device over its own slice of the batch axis."""
    spec = PartitionSpec(AXIS)
    # No replication checks: the body never communicates, and its loops start from values
    # shared by all devices (the design's) that the checker would have marked by hand.
    return jax.shard_map(body, mesh=mesh(devices), in_specs=(PartitionSpec(), spec, spec),
                         out_specs=spec, check_vma=False)


def process() -> tuple[int, int]:
    """(this process's index, the process count): (0, 1) outside a distributed run."""
    return jax.process_index(), jax.process_count()


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 sent to stderr: the CPU collectives' library (Gloo) prints its
    connection to stdout, where it would corrupt a ``--json`` result."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def barrier(name: str):
    """Wait until every process got here (nothing to wait for in a single process)."""
    if jax.process_count() > 1:
        with _quiet_stdout():
            multihost_utils.sync_global_devices(f"gearjax:{name}")


def from_lead(values: np.ndarray) -> np.ndarray:
    """Process 0's ``values`` (int64) on every process."""
    values = np.asarray(values, np.int64)
    if jax.process_count() == 1:
        return values
    with _quiet_stdout():
        return np.asarray(multihost_utils.broadcast_one_to_all(values), np.int64)


def share(indices, index: int, count: int) -> list:
    """The part of ``indices`` that process ``index`` of ``count`` computes: every
    ``count``-th, so that an interrupted grid's rest is spread evenly over the processes."""
    return list(indices)[index::count]


def memory(device) -> float | None:
    """The bytes an accelerator ``device`` can hold (None for a CPU device or where unknown)."""
    if device.platform == "cpu":
        return None
    try:
        stats = device.memory_stats() or {}
    except (AttributeError, RuntimeError, NotImplementedError):
        return None
    limit = stats.get("bytes_limit")
    return float(limit) if limit else None


def chunk_for(device, run_bytes: float) -> int:
    """The automatic chunk (runs a device takes at once): ``CPU_CHUNK`` on a CPU, and on an
    accelerator as many runs of ``run_bytes`` as ``DEVICE_SHARE`` of its memory holds, at most
    ``MAX_CHUNK``."""
    total = memory(device)
    if total is None:
        return CPU_CHUNK
    return int(max(1, min(MAX_CHUNK, DEVICE_SHARE * total // max(run_bytes, 1.0))))
