"""The command line and the installed package."""
import json
import subprocess
import sys
import zipfile

import numpy as np
from conftest import ROOT, executed_ops, needs_verify

import generator


def zetagen(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "generator", *args], cwd=cwd, capture_output=True, text=True)


def test_models_lists_every_shipped_robot():
    out = zetagen("models")
    assert out.returncode == 0
    names = [line.split()[0] for line in out.stdout.splitlines()]
    assert names == generator.shipped_robots() == ["bartoszewicz3", "panda", "planar2", "puma560", "puma560_3", "ur5"]


def test_inspect_text_shows_n_p_basis_and_counts():
    out = zetagen("inspect", "bartoszewicz3")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    m = generator.exact_model("bartoszewicz3")
    assert f"n = 3 joints, p = {m.p} basis functions" in text
    for b in m.basis:
        assert f"  {b}\n" in text
    assert "d11      5" in text and "g3       1" in text


def test_inspect_json_matches_the_model():
    out = zetagen("inspect", "puma560", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    m = generator.exact_model("puma560")
    assert data["n"] == 6 and data["p"] == m.p and data["basis"] == m.basis
    assert [c["name"] for c in data["coefficients"]] == m.coefficients
    assert {c["name"]: c["terms"] for c in data["coefficients"]} == m.term_counts
    assert data["max_terms"] == max(m.term_counts.values())


def test_wheel_carries_templates_and_robots(tmp_path):
    """`pip install .` must give a working zetagen: the wheel holds the package data."""
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    (wheel,) = tmp_path.glob("zetagen-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for robot in generator.shipped_robots():
        assert f"generator/robots/{robot}.toml" in names
        assert f"generator/trajectories/{generator.default_trajectory(robot)}.toml" in names
    assert "generator/templates/inspect.txt.j2" in names
    assert "firmware_sim/plant.py" in names
    for data in ("generator/templates/controller.c.j2", "generator/templates/controller.h.j2", "generator/templates/paper.md.j2",
                 "firmware_sim/counting.hpp", "generator/control/robust.py"):
        assert data in names, data
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "zetagen = generator.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()


def test_inspect_names_the_default_trajectory():
    out = zetagen("inspect", "puma560")
    assert "default trajectory: puma560_default" in out.stdout


def test_simplify_json_matches_the_api():
    out = zetagen("simplify", "bartoszewicz3", "--zeta", "3", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory(generator.default_trajectory("bartoszewicz3"), m.robot)
    s = generator.simplify(m, 3, traj)
    assert [e["index"] for e in data["selected"]] == list(s.selected)
    assert [c["bound"] for c in data["coefficients"]] == [float(b) for b in s.bounds["alpha"]]
    text = zetagen("simplify", "bartoszewicz3", "--zeta", "3").stdout
    for e in data["selected"]:
        assert e["function"] in text
    # why more functions than zeta (issue 22): those of the coefficients with at most zeta terms, which Eq. 8 keeps
    # exact, counted here from the exact model's K rows that are not simplified
    exact_rows = [r for r in range(m.K.shape[0]) if r not in s.simplified]
    kept = set(np.flatnonzero(np.any(m.K[exact_rows] != 0, axis=0))) - set(s.selected)
    assert all(np.count_nonzero(m.K[r]) <= 3 for r in exact_rows) and kept
    assert (f"{len(s.used_functions())} basis functions evaluated (3 selected and {len(kept)} that the coefficients of at "
            "most zeta terms keep exactly)") in text


def test_simplify_zeta_out_of_range_exits_2():
    for bad in ("0", "12"):
        out = zetagen("simplify", "bartoszewicz3", "--zeta", bad)
        assert out.returncode == 2
        assert out.stderr.count("\n") == 1 and "--zeta" in out.stderr and "1..11" in out.stderr
        assert "Traceback" not in out.stderr


def test_simplify_workspace_per_coefficient_and_bounds_in_json():
    out = zetagen("simplify", "puma560_3", "--zeta", "2", "--workspace", "--per-coefficient", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    m = generator.exact_model("puma560_3")
    s = generator.simplify(m, 2, workspace=True, per_coefficient=True)
    assert data["domain"] == "workspace" and data["per_coefficient"] and data["trajectory"] is None
    assert [c["bound"] for c in data["coefficients"]] == [float(b) for b in s.bounds["alpha"]]
    assert data["matrices"]["D"] == s.bounds["D"].tolist()
    fitted = [c["fitted_on"] for c in data["coefficients"] if c["simplified"]]
    assert fitted == [[m.basis[l] for l in f] for f in s.fits]


def test_simplify_tracking_and_payload_columns():
    out = zetagen("simplify", "bartoszewicz3", "--zeta", "2", "--initial-error", "0.2", "--payload", "0.8,1.2",
                  "--friction-uncertainty", "0.1", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["matrices_from"] == "Eq. 44" and data["error_set"]["V_max"] > 0.24
    for c in data["coefficients"]:
        assert c["Dalpha"] >= c["bound"] and c["payload_shortcut"] >= c["payload"] * (1 - 1e-9)
    text = zetagen("simplify", "bartoszewicz3", "--zeta", "2", "--initial-error", "0.2", "--payload", "0.8,1.2").stdout
    assert "Eq. 10" in text and "Eq. 44 k_m" in text and "Delta C" in text


def test_simplify_bad_options_exit_2_with_one_line():
    cases = [
        (["--workspace", "--trajectory", "bartoszewicz3_default"], "--trajectory"),
        (["--workspace", "--initial-error", "0.2"], "--initial-error"),
        (["--payload", "1.2,0.8"], "--payload"),
        (["--payload", "0.8"], "--payload"),
        (["--initial-error", "0.1,0.2"], "--initial-error"),
        (["--initial-error", "x"], "--initial-error"),
        (["--friction-uncertainty", "-1"], "--friction-uncertainty"),
    ]
    for extra, field in cases:
        out = zetagen("simplify", "bartoszewicz3", "--zeta", "2", *extra)
        assert out.returncode == 2, (extra, out.stderr)
        assert out.stderr.count("\n") == 1 and field in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_simulate_prints_the_summary_and_the_sampled_check(tmp_path):
    out = zetagen("simulate", "bartoszewicz3", "--law", "exact", "--dt", "0.004", "--t-final", "1", "--json",
                  "--plots", str(tmp_path / "plots"))
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["sampled_check"]["stable"] and data["Ts"] == 0.004 and not data["diverged"]
    assert {p.name for p in (tmp_path / "plots").iterdir()} == {"trajectory.png", "torques.png", "error_q1.png", "error_q2.png", "error_q3.png"}
    text = zetagen("simulate", "bartoszewicz3", "--law", "simplified", "--t-final", "0.5")
    assert text.returncode == 0 and "predicted UNSTABLE" in text.stdout and "warning" in text.stderr


def test_simulate_bad_options_exit_2(tmp_path):
    bad = tmp_path / "g.toml"
    bad.write_text("W = -1\n")
    for extra, field in ((["--law", "pid"], "--law"), (["--law", "exact", "--payload", "0"], "--payload"),
                         (["--law", "exact", "--gains", str(bad)], "W"), (["--law", "robust", "--zeta", "99"], "--zeta"),
                         (["--law", "exact", "--dt", "-1"], "--dt")):
        out = zetagen("simulate", "bartoszewicz3", *extra)
        assert out.returncode == 2, (extra, out.stderr)
        assert out.stderr.count("\n") == 1 and field in out.stderr and "Traceback" not in out.stderr


def test_paper_writes_figures_data_and_the_table(tmp_path):
    out = zetagen("paper", "--out", str(tmp_path / "paper"), "--doc", str(tmp_path / "repro.md"), "--t-final", "0.5")
    assert out.returncode == 0, out.stderr
    folder = tmp_path / "paper"
    names = {p.name for p in folder.iterdir()}
    for fig in ("fig2", "fig3", "fig4a", "fig4b", "fig4c", "fig5", "fig6a", "fig6b", "fig6c"):
        assert f"ts10ms_{fig}.png" in names
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["limits"]["paper"]["exact@1"] < 0.01  # 10 ms is past the limit for this arm
    doc = (tmp_path / "repro.md").read_text()
    assert "](paper/ts10ms_fig2.png)" in doc and "| claim | where | measured | verdict |" in doc
    # every claim has one of the four verdicts, and the choices behind them stand next to the table
    assert {c["verdict"] for c in summary["claims"]} <= {"yes", "no", "neither converged", "not assessed (a run diverged)"}
    assert "### What the verdicts rest on" in doc and "**Velocity limits**" in doc and "**The adaptive law's E_q**" in doc


@needs_verify
def test_demo_runs_the_whole_job(tmp_path):
    out = zetagen("demo", "--out", str(tmp_path / "demo"))
    assert out.returncode == 0, out.stdout + out.stderr
    names = {p.name for p in (tmp_path / "demo").iterdir()}
    assert {"bartoszewicz3.h", "bartoszewicz3.c", "report.json", "summary.json", "trajectory.png", "torques.png"} <= names
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert all(v["outcome"] == "pass" for v in summary["checks"].values()), summary["checks"]
    assert summary["status"] == 0 and "cortex-m4 build" in summary["checks"] and "no allocator" in summary["checks"]
    # designed gains at 2 ms, else 1 ms (the demo's time is a benchmark's figure, not a test's: the suite runs it loaded)
    assert summary["gains"] == "designed" and summary["dt"] in (0.002, 0.001)
    # the realistic loop's figures, and the verdict the demo prints with them, from the same numbers
    real = summary["realistic"]
    assert not real["diverged"] and real["tolerance"] == 1e-3
    assert real["within"] == (real["max_error_final_second"] <= real["tolerance"])
    assert "realistic loop from 0.2 rad" in out.stdout and ("NOT within" in out.stdout) == (not real["within"])
    assert "all checks passed" in out.stdout and "[" in out.stdout  # progress lines
    # where the exact law is the cheaper one, the demo says why one would simplify (issue 22)
    cheaper = summary["ops"]["total"] < summary["ops_exact"]["total"]
    assert ("why the simplified law although the exact one is cheaper" in out.stdout) == (not cheaper)
    # the same loop against MuJoCo (a dependency, so installed): it tracks as the RK4 plant does, to the RK4 plant's
    # step error amplified by the sign term at most as much as verify's closed-loop check allows (1e-6 rad)
    mj = summary["mujoco"]
    assert not mj["diverged"] and mj["max_difference_from_rk4"] <= 1e-6 and "against MuJoCo: RMS q_e" in out.stdout


def test_ops_zeta_sweep(tmp_path):
    out = zetagen("ops", "planar2", "--zeta-sweep", "--dt", "0.002", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    m = generator.exact_model("planar2")
    assert [r["zeta"] for r in data["rows"]] == list(range(1, m.p + 1))
    assert data["rows"][-1]["largest_bound"] == 0.0
    # each row's counts, by kind, are what the C of that zeta's law executes in one step (the instrumented build)
    from generator.control import ExactLaw, SimplifiedLaw, make_gains

    g = make_gains(m.n, dt=0.002)
    traj = generator.load_trajectory("planar2_default", m.robot)
    for r in data["rows"][:int(np.count_nonzero(m.K, axis=1).max())]:  # past the largest term count the rows repeat
        law = SimplifiedLaw(generator.simplify(m, r["zeta"], traj), g)
        check = executed_ops(law, "simplified", r["ops"], tmp_path / str(r["zeta"]))
        assert check.passed is True, (r["zeta"], check.detail)
    # the exact law in the factorisation of C the sweep counted (the cheaper one, what generate emits)
    check = executed_ops(ExactLaw(m, g, data["exact"]["coriolis"]), "exact", data["exact"]["ops"], tmp_path / "exact")
    assert check.passed is True, check.detail
    bad = zetagen("ops", "planar2")
    assert bad.returncode == 2 and "--zeta-sweep" in bad.stderr
