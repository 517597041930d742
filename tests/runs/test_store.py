"""The run store: atomic writes, locks, manifests and statuses."""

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

# ------------------------------------------------------------------ 8. atomic writes

def test_write_atomic_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "file.json"
    write_atomic(target, "one")
    write_atomic(target, b"two")
    write_atomic(target, json.dumps({"three": 3}))
    assert json.loads(target.read_text()) == {"three": 3}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.json"]

    (tmp_path / "folder").mkdir()  # cannot replace a directory by a file
    with pytest.raises(OSError):
        write_atomic(tmp_path / "folder", "x")
    with pytest.raises(TypeError):  # not text or bytes: fails mid-write
        write_atomic(target, 123)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.json", "folder"]
    assert json.loads(target.read_text()) == {"three": 3}  # the old content survives a failed write


def test_a_run_being_executed_is_locked(tmp_path):
    from moo.runs import RunStore

    run = start_run(NSGA, {"pop": 8, "gen": 2, "seed": 1}, root=tmp_path)
    with run.locked():
        (run.folder / ".lock").write_text("1")  # pid 1 is alive: another executor
        with pytest.raises(RunError, match="being executed by process 1"):
            with RunStore(tmp_path).open(run.id).locked():
                pass
    assert not (run.folder / ".lock").exists()


def test_statuses_and_the_manifest(tmp_path):
    from moo.runs import RunStatus

    assert {s.value for s in RunStatus} == {"queued", "running", "completed", "failed", "interrupted",
                                            "cancelled"}
    assert [s for s in RunStatus if s.is_finished()] == [RunStatus.COMPLETED, RunStatus.FAILED,
                                                         RunStatus.CANCELLED]
    assert [s for s in RunStatus if s.is_resumable()] == [RunStatus.FAILED, RunStatus.INTERRUPTED,
                                                          RunStatus.CANCELLED]
    run = start_run(NSGA, {"pop": 8, "gen": 2, "seed": 1}, root=tmp_path)
    m = json.loads((run.folder / "run.json").read_text())  # plain JSON strings, not enum reprs
    assert m["status"] == "completed" and run.status is RunStatus.COMPLETED
    assert m["kind"] == "run" and m["objectives"] == OBJECTIVES and m["maximize"] == []
    assert set(m["progress"]) == {"generation", "evaluations", "feasible", "hypervolume", "elapsed"}
    assert m["progress"]["evaluations"] == len(read_csv(run.folder / "evaluations.csv"))


def test_a_checkpoint_of_another_version_is_a_clear_error(tmp_path):
    run = start_run(NSGA, {"pop": 8, "gen": 2, "seed": 1}, root=tmp_path)
    run.update(status="interrupted")
    # A pickle naming the generation-loop state where the code before this package kept it
    (run.folder / "checkpoint.pkl").write_bytes(b"cmoo.runs\n_State\n.")
    with pytest.raises(RunError, match="written by another version of railmoo"):
        resume_run(run.id, root=tmp_path)
