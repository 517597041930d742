"""Bounded load on loopback: 20 concurrent clients, 2 000 status/front requests while one
run executes (``--workers 1``). No request may fail; the p95 latency is printed (the
issue's target is < 100 ms; speed is judged by ``make bench``, not asserted here)."""

from __future__ import annotations

import pytest

from moo.service.load import load_lines, service_benchmark


@pytest.mark.slow
def test_twenty_clients_two_thousand_requests_while_a_run_executes(capsys, tmp_path):
    r = service_benchmark(clients=20, requests=2000, runs_dir=tmp_path)
    with capsys.disabled():
        print("\n" + "\n".join(load_lines(r)))
    assert r["requests"] == 2000
    assert r["errors"] == 0, r["error_sample"]
    assert r["run_status"] == "running" and r["generations_during_load"] >= 1  # the run did execute
    assert r["front_size"] > 0
