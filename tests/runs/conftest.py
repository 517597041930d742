"""Fixtures of the run tests: an uninterrupted CLI run and a small finished run."""

import subprocess

import pytest

from moo.runs import start_run
from run_checks import ENV, KILLED, MOO, NSGA, ROOT


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """An uninterrupted ``moo run`` (subprocess, one BLAS thread) of the killed runs' settings."""
    store = tmp_path_factory.mktemp("clean")
    r = subprocess.run([MOO, "run", NSGA, *KILLED, "--name", "clean", "--runs-dir", str(store)],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return store / "clean"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A finished small NSGA-II run (in this process)."""
    store = tmp_path_factory.mktemp("small")
    run = start_run(NSGA, algorithm={"pop": 20, "gen": 8, "seed": 4}, name="small", root=store)
    return run
