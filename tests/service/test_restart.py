"""A real server on loopback killed with SIGKILL while two runs execute, then started
again: both runs complete with the fronts and logs of uninterrupted runs (references:
``start_run`` in this process with the same seeds)."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest
from run_checks import assert_same_result

from moo.runs import start_run

ROOT = Path(__file__).resolve().parents[2]
NSGA = "younesian2009.toml"
RUNS = {"alpha": {"pop": 30, "gen": 60, "seed": 11}, "beta": {"pop": 30, "gen": 60, "seed": 12}}


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    root = tmp_path_factory.mktemp("references")
    return {name: start_run(ROOT / "problems" / NSGA, s, name=name, root=root).folder for name, s in RUNS.items()}


def generation(server, run_id):
    return server.get(f"/api/runs/{run_id}").json()["progress"]["generation"]


@pytest.mark.slow
def test_sigkill_while_two_runs_execute_then_restart(server_factory, references, tmp_path):
    runs_dir = tmp_path / "runs"
    server = server_factory(runs_dir, workers=2).start()
    for name, s in RUNS.items():
        r = server.post("/api/runs", json={"problem": NSGA, "name": name, **s})
        assert r.status_code == 202, r.text
    server.wait_for(lambda: all(generation(server, n) >= 5 for n in RUNS), what="both runs at generation 5")
    workers = worker_pids(server.proc.pid)
    assert len(workers) == 2
    at_kill = {n: server.get(f"/api/runs/{n}").json() for n in RUNS}
    server.kill()
    assert all(m["status"] == "running" for m in at_kill.values()), at_kill
    assert all(m["progress"]["generation"] < RUNS[n]["gen"] for n, m in at_kill.items())

    # the workers die with the server (parent-death signal): nothing executes any more
    t0 = time.monotonic()
    while any(os.path.exists(f"/proc/{p}") and _state(p) != "Z" for p in workers):
        assert time.monotonic() - t0 < 10, "worker processes outlived the server"
        time.sleep(0.05)

    restarted = server_factory(runs_dir, workers=2).start()
    restarted.wait_for(lambda: all(restarted.get(f"/api/runs/{n}").json()["status"] == "completed" for n in RUNS),
                       what="both runs completed after the restart")
    for name in RUNS:
        m = restarted.get(f"/api/runs/{name}").json()
        assert m["job"]["restarts"] == 1
        assert_same_result(runs_dir / name, references[name])
        front = restarted.get(f"/api/runs/{name}/front?format=csv").content
        assert front == (references[name] / "front.csv").read_bytes()


def worker_pids(server_pid):
    """Pids of the worker processes of a server (its children running moo.service.worker)."""
    out = []
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":\t", 1) for line in status.read_text().splitlines() if ":\t" in line)
            cmd = (status.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields.get("PPid", "0").strip()) == server_pid and b"moo.service.worker" in cmd:
            out.append(int(status.parent.name))
    return out


def _listen(url):
    import httpx

    try:
        with httpx.stream("GET", url, timeout=60) as s:
            for _ in s.iter_text():
                pass
    except httpx.HTTPError:
        pass


def _state(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


@pytest.mark.slow
def test_polite_stop_interrupts_and_the_next_start_resumes(server_factory, tmp_path):
    runs_dir = tmp_path / "runs"
    server = server_factory(runs_dir, workers=1).start()
    s = {"pop": 30, "gen": 160, "seed": 13}  # ~15 s here: outlasts generation 3 and the 3 s of a polite stop
    server.post("/api/runs", json={"problem": NSGA, "name": "alpha", **s})
    server.wait_for(lambda: generation(server, "alpha") >= 3, what="generation 3")
    listener = threading.Thread(target=_listen, args=(server.url + "/api/runs/alpha/events",), daemon=True)
    listener.start()  # an open event stream must not keep the server up
    time.sleep(0.5)
    t0 = time.monotonic()
    server.stop()  # SIGTERM: the worker marks its run interrupted and exits
    assert time.monotonic() - t0 < 15 and server.proc.returncode is not None
    manifest = json.loads((runs_dir / "alpha" / "run.json").read_text())
    assert manifest["status"] == "interrupted"
    restarted = server_factory(runs_dir, workers=1).start()
    restarted.wait_for(lambda: restarted.get("/api/runs/alpha").json()["status"] == "completed", what="completion")
    reference = start_run(ROOT / "problems" / NSGA, s, name="alpha", root=tmp_path / "reference")
    assert_same_result(runs_dir / "alpha", reference.folder)
