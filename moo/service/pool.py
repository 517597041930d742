"""The service's worker processes: started, watched, restarted, stopped.

Each worker is a child process that dies with the server (Linux parent-death signal), so
a killed server leaves no job executing; at the next start their jobs, whose worker is
gone, are re-queued and resume from their checkpoints.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading

from ..parallel import single_thread_env
from ..runs import RunStore, heartbeats, recover_jobs
from .worker import MODULE, worker_alive


def _die_with_parent():
    """In the child, before exec: SIGKILL when the parent thread ends (prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
    except OSError:
        pass  # not Linux: the worker still stops when it sees it is orphaned


class WorkerPool:
    """``count`` worker processes on the run store ``root``.

    Parameters
    ----------
    root : path
        Run store.
    count : int
        Worker processes (jobs executed at once).
    dask : str, optional
        Scheduler address the workers evaluate on.
    stale_after : float
        Seconds without heartbeat after which a running job counts as abandoned.
    """

    def __init__(self, root, count=1, dask=None, stale_after=60.0):
        self.store = RunStore(root)
        self.count, self.dask, self.stale_after = count, dask, stale_after
        self.procs = []
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = None

    def _spawn(self):
        cmd = [sys.executable, "-m", MODULE, "--runs-dir", str(self.store.root),
               "--parent", str(os.getpid())]
        if self.dask:
            cmd += ["--dask", self.dask]
        return subprocess.Popen(cmd, env=single_thread_env(), preexec_fn=_die_with_parent)

    def start(self):
        """Re-queue the jobs a previous server left, then start the workers."""
        recovered = recover_jobs(self.store, worker_alive, full=True)
        if recovered:
            sys.stderr.write(f"moo serve: {len(recovered)} job(s) left by the last server re-queued, to resume "
                             f"from their checkpoints: {', '.join(recovered)}\n")
        self._thread = threading.Thread(target=self._supervise, name="moo-workers", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        return self

    def _supervise(self):
        # The workers are spawned from this thread: their parent-death signal follows it.
        self.procs = [self._spawn() for _ in range(self.count)]
        self._ready.set()
        while not self._stop.wait(1.0):
            try:
                self.kill_hung()
                for i, proc in enumerate(self.procs):
                    if proc.poll() is not None:  # crashed or killed: its job goes back to the queue
                        recover_jobs(self.store, worker_alive, full=True)
                        self.procs[i] = self._spawn()
                recover_jobs(self.store, worker_alive)  # reads the heartbeats only
            except Exception as exc:  # keep supervising: the workers depend on this thread
                sys.stderr.write(f"moo serve: worker supervision: {type(exc).__name__}: {exc}\n")
        for proc in self.procs:  # a polite stop: running jobs are marked interrupted
            proc.terminate()
        for proc in self.procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def kill_hung(self):
        """SIGKILL our workers whose job's heartbeat is older than ``stale_after`` (a hung
        process); the supervision loop then re-queues the job and starts a new worker."""
        ours = {p.pid: p for p in self.procs if p.poll() is None}
        for pid, age in heartbeats(self.store):
            if pid in ours and age > self.stale_after:
                sys.stderr.write(f"moo serve: worker {pid} sent no heartbeat for {age:.0f} s; restarting it\n")
                ours[pid].kill()
                ours[pid].wait()

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
