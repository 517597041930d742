"""Sweeps and deviation studies."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from moo.runs import RunError, RunStore, start_run
from moo.studies import deviation, parse_values, sweep, track_classes


def test_parse_values():
    assert parse_values("15:55:5", "speed") == [15, 20, 25, 30, 35, 40, 45, 50, 55]
    assert parse_values("2,4,6", "e") == [2.0, 4.0, 6.0]
    assert parse_values("0.5:1.5:0.1", "sigma")[-1] == pytest.approx(1.5)
    for bad in ("55:15:5", "1:2", "a,b", "1:5:0"):
        with pytest.raises(ValueError, match="expected"):
            parse_values(bad, "speed")


def bergstrasser(C):
    return (4 * C + 2) / (4 * C - 3)


def test_secondary_stress_follows_bergstrasser_over_d_cubed(tmp_path):
    # Static load dominating: τ ≈ K_B(C)·8·D·F/(π d³) with F fixed by statics, so
    # tau_rms_total_max@secondary ∝ K_B(D/d)/d³ as d_s is scaled (seed 003, Table 3).
    run = start_run("problems/younesian2009-6dof.toml", {"pop": 16, "gen": 3, "seed": 4}, root=tmp_path)
    sigmas = np.round(np.arange(0.7, 1.5001, 0.1), 10)
    study = deviation(run.id, design="baseline", sigmas=sigmas, root=tmp_path)
    t = study.table("deviation.csv")
    d = t[t.parameter == "d_s"].sort_values("sigma")
    d0 = float(d.loc[d.sigma == 1.0, "value"].iloc[0])
    D = 0.2
    expected = bergstrasser(D / d["value"]) / d["value"] ** 3
    expected = expected / (bergstrasser(D / d0) / d0**3)
    measured = d["tau_rms_total_max@secondary"] / float(d.loc[d.sigma == 1.0, "tau_rms_total_max@secondary"].iloc[0])
    assert np.max(np.abs(measured.to_numpy() / expected.to_numpy() - 1)) < 0.02
    # Each parameter gets the full σ range, and the operating parameters too.
    assert set(t.parameter) == {"c_p", "c_s", "d_p", "d_s", "speed", "eccentricity"}
    assert (t.groupby("parameter").size() == len(sigmas)).all()


def test_deviation_needs_a_run_and_a_design(tmp_path):
    with pytest.raises(RunError, match="unknown run"):
        deviation("nope", root=tmp_path)
    run = start_run("problems/younesian2009-6dof.toml", {"pop": 8, "gen": 1, "seed": 4}, root=tmp_path)
    if run.front() is None:  # nothing feasible yet: the error says what to do
        with pytest.raises(RunError, match="--design baseline"):
            deviation(run.id, root=tmp_path)


def test_sweep_reports_every_condition(tmp_path):
    sw = sweep("problems/younesian2009-ga.toml", [20.0, 55.0], [2.0, 6.0], [4],
               algorithm={"pop": 16, "gen": 5, "seed": 2}, workers=2, root=tmp_path)
    table = sw.table("sweep.csv")
    assert len(table) == 4  # nothing dropped
    assert set(zip(table.speed, table.eccentricity)) == {(20.0, 2.0), (20.0, 6.0), (55.0, 2.0), (55.0, 6.0)}
    for _, row in table.iterrows():
        feasible = row["feasible"] in (True, "True")
        if feasible:
            assert row["tau_peak_max"] <= 500e6
            assert row["margin:tau_peak_max<= [SI]"] >= 0
        else:
            assert row["chosen"] == "least infeasible"
            assert row["tau_peak_max"] > 500e6 or row["reason"]
        # Each condition is an independent run in the store.
        run = RunStore(tmp_path).open(row["run"])
        assert run.manifest()["status"] == "completed"
        op = run.spec().operating
        assert (op.speed, op.eccentricity) == (row["speed"], row["eccentricity"])


@pytest.mark.slow
def test_killed_sweep_resumes_keeping_finished_conditions(tmp_path):
    args = [sys.executable, "-m", "moo.cli", "sweep", "problems/younesian2009-ga.toml",
            "--speed", "15:45:10", "--eccentricity", "2,4", "--track-class", "4",
            "--pop", "16", "--gen", "6", "--seed", "3", "--workers", "2"]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    killed = tmp_path / "killed"
    proc = subprocess.Popen(args + ["--runs-dir", str(killed), "--name", "sw"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    manifest = killed / "sw" / "run.json"
    deadline = time.time() + 60
    while time.time() < deadline:
        if manifest.exists() and json.loads(manifest.read_text())["progress"]["conditions_done"] >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    m = json.loads(manifest.read_text())
    assert m["status"] == "running" and 2 <= m["progress"]["conditions_done"] < 8
    finished = {p.name: (p / "evaluations.csv").stat().st_mtime_ns for p in killed.iterdir()
                if p.name != "sw" and (p / "run.json").exists()
                and json.loads((p / "run.json").read_text()).get("status") == "completed"}
    assert finished
    out = subprocess.run([sys.executable, "-m", "moo.cli", "resume", "sw", "--runs-dir", str(killed),
                          "--workers", "2"], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    # Finished conditions were kept, not redone: their logs were not written again.
    for name, mtime in finished.items():
        assert (killed / name / "evaluations.csv").stat().st_mtime_ns == mtime
    clean = tmp_path / "clean"
    out = subprocess.run(args + ["--runs-dir", str(clean), "--name", "sw"], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    a = pd.read_csv(killed / "sw" / "sweep.csv")
    b = pd.read_csv(clean / "sw" / "sweep.csv")
    pd.testing.assert_frame_equal(a, b)


# ------------------------------------------------------------------ issue 10, items 7 and 8

def test_close_values_get_a_run_each_and_round_values_keep_their_ids(tmp_path):
    from moo.studies import Condition

    assert Condition(20.0, 2.0, 4).run_id("s") == "s.v20-e2-c4"  # ids of existing sweeps are kept
    assert Condition(0.5, -1e-05, None).run_id("s") == "s.v0p5-em1em05"
    sw = sweep("problems/younesian2009-ga.toml", [20.000001, 20.000002], None, None,
               algorithm={"pop": 8, "gen": 1, "seed": 1}, root=tmp_path)
    table = sw.table("sweep.csv")
    assert len(table) == 2 and table["run"].nunique() == 2, table["run"].tolist()
    for _, row in table.iterrows():
        assert RunStore(tmp_path).open(row["run"]).spec().operating.speed == row["speed"]
    assert sorted(table["speed"]) == [20.000001, 20.000002]


def test_plan_sweep_refuses_repeated_values_and_colliding_run_ids(tmp_path, monkeypatch):
    import moo.studies as studies

    problem = "problems/younesian2009-ga.toml"
    for args, message in (
        (([20, 20], None, None), "--speed 20,20: 20 is given twice"),
        (([20], [2, 3, 2.0], None), "--eccentricity 2,3,2: 2 is given twice"),
        ((None, None, [4, 5, 4]), "--track-class 4,5,4: 4 is given twice"),
    ):
        with pytest.raises(ValueError, match=message):
            studies.plan_sweep(problem, *args, root=tmp_path / "runs")
    # Run ids that coincide (here with the old 6-digit tags) are refused too.
    monkeypatch.setattr(studies, "_tag", lambda v: f"{v:g}".replace("-", "m").replace(".", "p"))
    with pytest.raises(ValueError, match="run id"):
        studies.plan_sweep(problem, [20.000001, 20.000002], None, None, root=tmp_path / "runs")
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())  # no folder made


def test_swept_values_are_finite_and_track_classes_whole(tmp_path, capsys):
    from moo.cli import main
    from moo.studies import plan_sweep

    assert track_classes(parse_values("4,5", "track-class")) == [4, 5]
    assert track_classes(parse_values("4:6:1", "track-class")) == [4, 5, 6]
    for text, name, message in (("4.9", "track-class", "4.9 is not an integer"),
                                ("4.5,5", "track-class", "4.5 is not an integer"),
                                ("nan", "track-class", "not a finite number"),
                                ("15:nan:5", "speed", "not a finite number"),
                                ("15:inf:5", "speed", "not a finite number"),
                                ("0,-inf", "eccentricity", "not a finite number"),
                                ("0:1e308:1e-308", "speed", "expected")):
        with pytest.raises(ValueError, match=message):
            values = parse_values(text, name)
            if name == "track-class":
                track_classes(values)
    with pytest.raises(ValueError, match="4.9 is not an integer"):
        plan_sweep("problems/younesian2009-ga.toml", None, None, [4.9], root=tmp_path / "runs")
    code = main(["sweep", "problems/younesian2009-ga.toml", "--track-class", "4.9", "--pop", "8", "--gen", "1",
                 "--runs-dir", str(tmp_path / "cli")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: --track-class 4.9: 4.9 is not an integer track class"), err
    assert not (tmp_path / "cli").exists() or not any((tmp_path / "cli").iterdir())
