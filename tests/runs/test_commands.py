"""The run commands on the command line: bad input, show, runs, export."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import moo
from moo.parallel import BackendError
from moo.runs import RunError, RunStore, resume_run, start_run, write_atomic
from moo.spec import SpecError
from run_checks import *  # noqa: F403 - the shared checks and constants
from run_checks import _doc

# ------------------------------------------------------------------ 6. bad input

BAD_CLI = [
    (["run", NSGA, "--algorithm", "foo"], "invalid choice"),
    (["run", NSGA, "--pop", "3", "--gen", "2"], "pop"),
    (["run", NSGA, "--pop", "20", "--gen", "0"], "gen"),
    (["run", NSGA, "--pop", "20", "--evaluations", "10"], "evaluations"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--seed", "-1"], "seed"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--workers", "-1"], "--workers"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--workers", "0"], "--workers"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--name", "../evil"], "invalid run id"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--name", "a/b"], "invalid run id"),
    (["run", NSGA, "--pop", "20", "--gen", "2", "--name", ".."], "invalid run id"),
    (["run", NSGA, "--algorithm", "ga", "--pop", "20", "--gen", "2"], "one objective"),
    (["run", NSGA, "--algorithm", "slsqp"], "one objective"),
    (["run", GA, "--algorithm", "nsga2", "--pop", "20", "--gen", "2"], "two or more objectives"),
    (["run", GA, "--algorithm", "nsga3", "--pop", "20", "--gen", "2"], "two or more objectives"),
    (["run", NSGA, "--algorithm", "nsga3", "--pop", "8", "--gen", "2"], "reference"),
    (["run", "problems/nonexistent.toml"], "not found"),
    (["resume", "nope"], "unknown run"),
    (["resume", "../x"], "invalid run id"),
    (["resume", "small"], "nothing to resume"),
    (["show", "nope"], "unknown run"),
    (["export", "../small"], "invalid run id"),
]


@pytest.mark.parametrize("argv, message", BAD_CLI,
                         ids=[" ".join(Path(x).stem if x.startswith("problems/") else x for x in a)
                              for a, _ in BAD_CLI])
def test_bad_input_is_a_clear_error_and_leaves_no_folder(argv, message, small, capsys):
    store = small.folder.parent
    before = store_listing(store)
    outside = store_listing(store.parent)
    code, out, err = run_cli([*argv, "--runs-dir", store], capsys)
    assert code == 2
    assert message in err
    assert "Traceback" not in err
    if message != "invalid choice":  # argparse's own usage message otherwise
        assert err.startswith("error: ") and err.count("\n") == 1
    assert store_listing(store) == before == ["small"]
    assert store_listing(store.parent) == outside  # nothing beside the store either ('../evil')
    assert manifest(small.folder)["status"] == "completed"


@pytest.mark.slow
def test_unreachable_dask_scheduler(tmp_path, capsys):
    store = tmp_path / "runs"
    code, out, err = run_cli(["run", NSGA, "--pop", "20", "--gen", "2", "--dask", "tcp://127.0.0.1:1",
                              "--runs-dir", store], capsys)
    assert code == 2 and err.startswith("error: --dask tcp://127.0.0.1:1") and "Traceback" not in err
    assert store_listing(store) == []


# ------------------------------------------------------------------ 7. show, runs, export

def test_show_runs_export(small, capsys):
    store = small.folder.parent
    front = read_csv(small.folder / "front.csv")

    code, out, err = run_cli(["runs", "--runs-dir", store], capsys)
    assert code == 0, err
    line = next(l for l in out.splitlines() if l.startswith("small "))
    assert "completed" in line and "nsga2" in line

    for argv in (["show", "small"], ["show"]):  # default: the newest run
        code, out, err = run_cli([*argv, "--runs-dir", store], capsys)
        assert code == 0, err
        assert "MPa" in out and "m/s²" in out
        assert f"front: {len(front)} designs" in out
        knee = [l for l in out.splitlines() if l.startswith("knee point:")]
        assert len(knee) == 1
    # The knee (DESIGN §7): normalised by the front's ideal and nadir, the design farthest
    # from the line through the two extremes.
    F = front[OBJECTIVES].to_numpy(float)
    assert len(F) > 2
    Z = (F - F.min(axis=0)) / (F.max(axis=0) - F.min(axis=0))
    a, b = Z[Z[:, 0].argmin()], Z[Z[:, 1].argmin()]
    d = (b - a) / np.linalg.norm(b - a)
    k = front.iloc[np.argmax(np.abs(d[0] * (Z[:, 1] - a[1]) - d[1] * (Z[:, 0] - a[0])))]
    assert f"aw_max = {k['aw_max']:.4g} m/s²" in knee[0]
    assert f"tau_rms_total_max = {k['tau_rms_total_max'] * 1e-6:.4g} MPa" in knee[0]

    code, out, err = run_cli(["export", "small", "--format", "csv", "--runs-dir", store], capsys)
    assert code == 0, err
    header = out.splitlines()[0].split(",")
    assert set(VARS + OBJECTIVES + [LIMIT_METRIC, "feasible"]) <= set(header)
    assert out.encode() == (small.folder / "front.csv").read_bytes()

    code, out, err = run_cli(["export", "small", "--format", "json", "--runs-dir", store], capsys)
    assert code == 0, err

    def no_nan(name):
        raise AssertionError(f"{name} is not JSON")

    doc = json.loads(out, parse_constant=no_nan)
    assert doc["run"]["id"] == "small" and doc["run"]["status"] == "completed"
    assert len(doc["front"]) == len(front)
    for rec, (_, row) in zip(doc["front"], front.iterrows()):
        assert set(rec) == set(front.columns)
        for c in front.columns:  # the exported values are the stored ones, not rounded
            assert rec[c] == row[c], c
