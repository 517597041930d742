"""A bounded load test of the service on loopback (``moo bench --service``, and a test).

Concurrent clients send status and front requests while one run executes; latencies are
measured per request, client side.
"""

from __future__ import annotations

import concurrent.futures as cf
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

from ..parallel import single_thread_env


def measure(url, paths, clients=20, requests=2000, headers=None):
    """Send ``requests`` GETs, cycling over ``paths``, from ``clients`` concurrent clients.

    Returns a dict: requests, errors (status ≥ 400 or transport errors, with a sample),
    latency percentiles p50/p95/p99/max (s), wall time (s)."""
    import httpx

    per = [requests // clients + (i < requests % clients) for i in range(clients)]

    def client(i):
        times, failures = [], []
        with httpx.Client(base_url=url, headers=headers or {}, timeout=30) as http:
            for k in range(per[i]):
                path = paths[(i + k) % len(paths)]
                t0 = time.perf_counter()
                try:
                    r = http.get(path)
                    r.read()
                    if r.status_code >= 400:
                        failures.append(f"{path}: {r.status_code}")
                except httpx.HTTPError as exc:
                    failures.append(f"{path}: {type(exc).__name__}")
                times.append(time.perf_counter() - t0)
        return times, failures

    t0 = time.perf_counter()
    with cf.ThreadPoolExecutor(clients) as pool:
        results = list(pool.map(client, range(clients)))
    wall = time.perf_counter() - t0
    times = np.concatenate([r[0] for r in results])
    failures = [f for r in results for f in r[1]]
    p50, p95, p99 = np.percentile(times, [50, 95, 99])
    return {"requests": len(times), "errors": len(failures), "error_sample": failures[:5], "p50": p50,
            "p95": p95, "p99": p99, "max": float(times.max()), "wall": wall, "clients": clients}


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def service_benchmark(clients=20, requests=2000, problem="younesian2009.toml", pop=100, gen=400, runs_dir=None):
    """Start ``moo serve --workers 1`` on loopback, launch one run, and load the service
    with status and front requests while it executes. Returns :func:`measure`'s dict plus
    the generations the run advanced during the load."""
    import httpx

    tmp = None
    if runs_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="moo-load-")
        runs_dir = tmp.name
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    env = single_thread_env()
    log = tempfile.TemporaryFile()  # the server's output, shown if it fails
    server = subprocess.Popen([sys.executable, "-m", "moo.cli", "serve", "--port", str(port), "--workers", "1",
                               "--runs-dir", str(runs_dir)], env=env, stdout=log, stderr=log)
    try:
        _wait(lambda: httpx.get(url + "/openapi.json", timeout=1).status_code == 200, server, "the server", log)
        run_id = httpx.post(url + "/api/runs", json={"problem": problem, "pop": pop, "gen": gen},
                            timeout=30).json()["id"]
        status = url + f"/api/runs/{run_id}"
        _wait(lambda: httpx.get(status, timeout=5).json()["progress"]["generation"] >= 2, server, "generation 2",
              log)
        before = httpx.get(status, timeout=5).json()
        out = measure(url, [f"/api/runs/{run_id}", f"/api/runs/{run_id}/front"], clients, requests)
        after = httpx.get(status, timeout=5).json()
        # baseline in the same conditions: the cached OpenAPI document (no run-store access)
        out["baseline"] = measure(url, ["/openapi.json"], clients, requests)
        out["run_status"] = after["status"]
        out["generations_during_load"] = after["progress"]["generation"] - before["progress"]["generation"]
        out["front_size"] = httpx.get(status + "/front", timeout=30).json()["size"]
        httpx.post(status + "/cancel", timeout=5)
        return out
    finally:
        server.terminate()
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()
        if tmp is not None:
            tmp.cleanup()


def _wait(cond, proc, what, log, timeout=120):
    import httpx

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            log.seek(0)
            raise RuntimeError(f"moo serve exited ({proc.returncode}) while waiting for {what}: "
                               f"{log.read().decode(errors='replace')[-2000:]}")
        try:
            if cond():
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"timed out waiting for {what}")


def load_lines(r):
    """The printed lines of ``moo bench --service``."""
    lines = [f"service load: {r['requests']} status/front requests from {r['clients']} concurrent clients "
            f"on loopback, one run executing (--workers 1), {r['wall']:.1f} s",
            f"  errors {r['errors']}   latency p50 {1e3 * r['p50']:.1f} ms   p95 {1e3 * r['p95']:.1f} ms   "
            f"p99 {1e3 * r['p99']:.1f} ms   max {1e3 * r['max']:.1f} ms   (target p95 < 100 ms)",
            f"  the run advanced {r['generations_during_load']} generations meanwhile; "
            f"front of {r['front_size']} designs"]
    b = r.get("baseline")
    if b:
        lines.append(f"  baseline GET /openapi.json, same load: p95 {1e3 * b['p95']:.1f} ms; "
                     f"status/front p95 = {r['p95'] / b['p95']:.2f} × baseline")
    return lines
