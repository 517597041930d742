"""Shared pieces of the service tests: an in-process app, and a real server on loopback."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[2]
MOO = str(Path(sys.executable).with_name("moo"))
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


@pytest.fixture
def service(tmp_path):
    """(TestClient, run store) of an app with no worker processes: tests execute jobs
    themselves with :func:`moo.service.worker.work_once`."""
    from moo.service.app import create_app

    store = tmp_path / "runs"
    app = create_app(store, ROOT / "problems", tmp_path / "reports")
    with TestClient(app, base_url="http://127.0.0.1") as client:
        yield client, store


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``moo serve`` in a subprocess on a free loopback port."""

    def __init__(self, runs_dir, workers=1, token=None, log=None, extra=()):
        self.runs_dir, self.workers, self.token, self.extra = Path(runs_dir), workers, token, list(extra)
        self.log = Path(log or self.runs_dir.parent / "server.log")
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc = None

    def start(self, timeout=60):
        cmd = [MOO, "serve", "--port", str(self.port), "--workers", str(self.workers),
               "--runs-dir", str(self.runs_dir), *self.extra]
        if self.token:
            cmd += ["--token", self.token]
        with open(self.log, "ab") as fh:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=fh, stderr=fh)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if self.proc.poll() is not None:
                pytest.fail(f"moo serve exited with {self.proc.returncode}: {self.log.read_text()}")
            try:
                if httpx.get(self.url + "/openapi.json", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        pytest.fail(f"moo serve did not answer within {timeout} s: {self.log.read_text()}")

    def headers(self):
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def get(self, path, **kw):
        return httpx.get(self.url + path, headers=self.headers(), timeout=30, **kw)

    def post(self, path, **kw):
        return httpx.post(self.url + path, headers=self.headers(), timeout=30, **kw)

    def kill(self):
        """SIGKILL, as a crash or an OOM kill would."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def wait_for(self, cond, timeout=300, what="condition"):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            value = cond()
            if value:
                return value
            if self.proc.poll() is not None:
                pytest.fail(f"moo serve exited while waiting for {what}: {self.log.read_text()}")
            time.sleep(0.05)
        pytest.fail(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def server_factory(tmp_path):
    servers = []

    def make(runs_dir=None, **kw):
        s = Server(runs_dir or tmp_path / "runs", **kw)
        servers.append(s)
        return s

    yield make
    for s in servers:
        s.stop()
