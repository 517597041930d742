"""Issue 10, item 13 (the service's part): Host headers that only start like a loopback
name, report GETs from other sites, run-store paths in 404s, and damaged progress lines.

References: RFC 9110 §7.2 (Host = uri-host [":" port], port = *DIGIT), the Fetch
metadata header Sec-Fetch-Site, and the run store's own files written here by hand.
"""

from __future__ import annotations

import json

import pytest
from moo.runs import RunStore
from moo.service.worker import work_once

from .test_api import NSGA, finished, parse_events

SMALL = {"problem": NSGA, "pop": 6, "gen": 3, "seed": 2}


# ------------------------------------------------------------------ 1. Host

@pytest.mark.parametrize("host", ["localhost:evil.com", "127.0.0.1:evil.com", "localhost:8000:evil.com",
                                  "localhost:", "localhost:80x", "[::1]evil.com", "[::1]:evil.com",
                                  "[::1]:80x", "[::1", ":8000", "", "localhost.evil.com"])
def test_a_host_that_only_starts_with_a_loopback_name_is_refused(service, host):
    client, _ = service
    r = client.get("/api/runs", headers={"Host": host})
    assert r.status_code == 400 and r.json()["error"] == "unknown host", host


@pytest.mark.parametrize("host", ["localhost", "127.0.0.1", "[::1]", "localhost:8000", "127.0.0.1:1",
                                  "[::1]:65535"])
def test_loopback_names_with_or_without_a_port_are_answered(service, host):
    client, _ = service
    assert client.get("/api/runs", headers={"Host": host}).status_code == 200, host


# ------------------------------------------------------------------ 2. no server paths in 404s

@pytest.mark.parametrize("path", ["", "/front", "/evaluations", "/report", "/events"])
def test_unknown_run_does_not_show_the_store_path(service, path):
    client, store = service
    client.post("/api/runs", json=SMALL)  # the store folder exists
    r = client.get(f"/api/runs/no-such-run{path}")
    assert r.status_code == 404
    assert r.json() == {"error": "unknown run", "detail": "unknown run 'no-such-run'"}
    assert str(store) not in r.text and "run.json" not in r.text
    for method, action in (("POST", "cancel"), ("POST", "resume")):
        r = client.request(method, f"/api/runs/no-such-run/{action}")
        assert r.status_code == 404 and r.json()["detail"] == "unknown run 'no-such-run'"


# ------------------------------------------------------------------ 3. damaged progress lines

def test_a_malformed_progress_line_is_skipped_by_the_event_stream(service):
    client, store = service
    run_id = finished(client, store, {**SMALL, "gen": 4})
    log = store / run_id / "progress.jsonl"
    lines = log.read_bytes().splitlines(keepends=True)
    assert len(lines) == 4
    damaged = [lines[0], b'{"generation": 2, "evalua\n', b"\xff\xfe not utf-8\n", b"[1, 2]\n",
               b'{"no": "generation"}\n', lines[1], lines[2], b"not json at all\n", lines[3]]
    log.write_bytes(b"".join(damaged))
    with client.stream("GET", f"/api/runs/{run_id}/events") as s:
        events = parse_events("".join(s.iter_text()))
    assert [int(e[1]) for e in events if e[0] == "generation"] == [1, 2, 3, 4]
    assert [e[2]["evaluations"] for e in events if e[0] == "generation"] == [6, 12, 18, 24]
    assert events[-1][0] == "status" and events[-1][2]["status"] == "completed"


# ------------------------------------------------------------------ 4. report GETs from other sites

def test_a_cross_site_report_get_is_refused_and_writes_nothing(service, tmp_path):
    client, store = service
    run_id = finished(client, store)
    reports = tmp_path / "reports"
    url = f"/api/runs/{run_id}/report"
    for headers in ({"Origin": "http://evil.example"}, {"Origin": "null"},
                    {"Origin": "http://127.0.0.1.evil.example"}, {"Sec-Fetch-Site": "cross-site"},
                    {"Origin": "http://127.0.0.1", "Sec-Fetch-Site": "cross-site"}):
        r = client.get(url, headers=headers)
        assert r.status_code == 403 and r.json()["error"] == "cross-site request", headers
        assert not reports.exists() or not any(reports.rglob("*")), headers
    # the service's own page, a typed address and clients without the headers still get it
    for headers in ({}, {"Origin": "http://127.0.0.1"}, {"Sec-Fetch-Site": "same-origin"},
                    {"Sec-Fetch-Site": "none"}):
        r = client.get(url, headers=headers)
        assert r.status_code == 200 and run_id in r.text, headers


def test_other_gets_are_not_refused_for_their_origin(service):
    client, store = service
    run_id = client.post("/api/runs", json=SMALL).json()["id"]
    cross = {"Origin": "http://evil.example", "Sec-Fetch-Site": "cross-site"}
    assert client.get(f"/api/runs/{run_id}", headers=cross).status_code == 200
    assert client.get("/api/runs", headers=cross).status_code == 200
    work_once(RunStore(store))
    assert client.get(f"/api/runs/{run_id}/front", headers=cross).status_code == 200
