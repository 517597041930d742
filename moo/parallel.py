"""Evaluation backends: serial, joblib (loky) and Dask, splitting a population into chunks.

Every backend evaluates the same chunks with the same code, and a design's metrics do
not depend on its batch, so serial, joblib and Dask give bit-identical results.
"""

from __future__ import annotations

import os

import numpy as np

from .evaluation import Evaluated, evaluate_arrays


# One BLAS thread per process: the evaluator's matrices are small (20 × 20), its speed is in
# batching, and the parallelism is across processes. Read by BLAS when numpy loads.
SINGLE_THREAD_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def single_thread_env():
    """This process's environment with BLAS pinned to one thread (for child processes)."""
    return {**os.environ, **SINGLE_THREAD_BLAS}


class BackendError(RuntimeError):
    """A parallel backend that cannot be used (bad worker count, unreachable scheduler)."""


def _merge(parts):
    """One :class:`~moo.evaluation.Evaluated` from the chunks' results, in order."""
    return Evaluated({k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics},
                     np.concatenate([p.feasible for p in parts]), [r for p in parts for r in p.reason],
                     np.concatenate([p.valid for p in parts]))


class SerialBackend:
    """Evaluate in this process."""

    name = "serial"
    workers = 1

    def evaluate(self, spec, X):
        return evaluate_arrays(spec, X)

    def close(self):
        pass


class JoblibBackend:
    """Split each population into ``workers`` chunks, one joblib task per chunk.

    Parameters
    ----------
    workers : int
        Processes (loky) and chunks per population.
    dask : str, optional
        Run the chunks through joblib's Dask backend instead: a scheduler address
        ("tcp://host:8786") or "local" for a LocalCluster on loopback.
    """

    def __init__(self, workers=2, dask=None):
        if not isinstance(workers, int) or workers < 1:
            raise BackendError(f"--workers: expected a whole number ≥ 1, got {workers!r}")
        self.workers, self.dask_address = workers, dask
        self.client = self.cluster = None
        for var, value in SINGLE_THREAD_BLAS.items():  # inherited by the worker processes
            os.environ.setdefault(var, value)
        if dask is not None:
            self._connect(dask)
        self.name = f"dask ({dask})" if dask else f"joblib loky × {workers}"

    def _connect(self, address):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - dask is a declared dependency
            raise BackendError(f"--dask needs dask.distributed: {exc}") from None
        try:
            if address == "local":
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                            host="127.0.0.1", dashboard_address=None,
                                            processes=True)
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout="5s")
        except (OSError, TimeoutError) as exc:
            raise BackendError(f"--dask {address}: cannot reach the Dask scheduler ({exc})") from None
        if address != "local":
            n = len(self.client.scheduler_info().get("workers", {}))
            if n == 0:
                raise BackendError(f"--dask {address}: the scheduler has no workers")

    def evaluate(self, spec, X):
        from joblib import Parallel, delayed, parallel_config

        chunks = [c for c in np.array_split(X, self.workers) if len(c)]
        tasks = (delayed(evaluate_arrays)(spec, c) for c in chunks)
        if self.client is not None:
            with parallel_config(backend="dask"):
                parts = Parallel(n_jobs=len(chunks))(tasks)
        else:
            parts = Parallel(n_jobs=self.workers, backend="loky")(tasks)
        return _merge(parts)

    def close(self):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None


def make_backend(workers=None, dask=None):
    """Serial when ``workers`` is 1 or unset and no Dask address is given."""
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise BackendError(f"--workers: expected a whole number ≥ 1, got {workers!r}")
    if dask is None and (workers is None or workers == 1):
        return SerialBackend()
    return JoblibBackend(workers or 2, dask)
