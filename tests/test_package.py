"""The generated folder (issue 22 items 4 and 5): one controller per folder, a README.md of its own, and headers and
messages that name the form the step takes."""
from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pytest
from conftest import needs

import generator
from generator.cli import main
from generator.control import ExactLaw, make_gains
from generator.control.factory import make_law
from generator.emit import exact_ops, render
from generator.package import describe

PLANAR = ["generate", "planar2", "--law", "exact", "--dt", "0.002"]
B3 = ["generate", "bartoszewicz3", "--law", "robust", "--zeta", "2", "--dt", "0.003"]


@pytest.fixture(scope="module")
def arm():
    return generator.exact_model("bartoszewicz3"), generator.load_trajectory("bartoszewicz3_default")


def _run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _snapshot(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


# --- item 5, headers: the header lists only what the step evaluates, and every message names the form ---


def test_a_recursive_exact_form_lists_no_basis_function(arm):
    """The Slotine-Li recursion takes sin and cos of the joints and never forms phi_l(q): its header lists none of
    the 11 functions (the Panda's listed 13257, 493 KB), report.json's basis_evaluated is empty, and the form is
    named. Its step has only the joints' sines and cosines (2 of each: q1 enters no coefficient), where evaluating
    the 11 functions directly would take more."""
    m, traj = arm
    law = ExactLaw(m, make_gains(3, dt=0.002), "slotine-li")
    gen = render(law, "exact", trajectory=traj)
    h = gen.files["bartoszewicz3.h"]
    assert gen.report["form"] == "slotine-li" and gen.report["basis_evaluated"] == []
    assert "basis functions evaluated" not in h and "zeta =" not in h
    assert "form: slotine-li (Slotine-Li recursion: no basis function is evaluated)" in h
    assert not any(f"*   {b}\n" in h for b in m.basis)
    assert gen.report["ops"]["sin"] <= m.n and gen.report["ops"]["cos"] <= m.n
    assert describe(gen.report) == "exact law, Slotine–Li recursion"


def test_a_basis_form_lists_the_functions_its_coefficients_use(arm):
    """The robust law at zeta = 2: the header lists the functions some coefficient of the simplified model has a
    nonzero on (recomputed here from its K), and the phrase says why there are more than zeta of them."""
    m, traj = arm
    law = make_law("robust", m, make_gains(3, dt=0.003), traj, zeta=2)
    gen = render(law, "robust", trajectory=traj, exact_ops=exact_ops(law))
    used = [m.basis[l] for l in np.flatnonzero(np.any(law.simplified.K != 0, axis=0))]
    h = gen.files["bartoszewicz3.h"]
    listed = re.findall(r"^ \*   (.+)$", h.split("basis functions evaluated")[1].split("operations per step")[0], re.M)
    assert listed == used and f"basis functions evaluated ({len(used)}):" in h
    kept = len(used) - len(set(gen.report["selected"]) & set(used))
    assert describe(gen.report).startswith(f"robust law, zeta = 2, {len(used)} functions evaluated (the 2 selected and "
                                           f"{kept} that the coefficients of at most zeta terms keep exactly), ")


def test_the_cli_names_the_form(tmp_path, capsys):
    code, out, _ = _run(capsys, *PLANAR, "--out", str(tmp_path / "p"))
    assert code == 0
    line = out.splitlines()[-1]
    report = json.loads((tmp_path / "p" / "report.json").read_text())
    # the two-joint arm's exact law is the customized Slotine-Li recursion: 53 operations, fewer than its basis forms
    assert report["form"] == "slotine-li"
    assert line == f"exact law, Slotine–Li recursion: {report['ops']['total']} operations per step " \
                   f"(exact law: {report['ops_exact']['total']})", line


# --- item 4: an output folder holds one controller ---


def test_the_same_controller_regenerates_into_its_own_folder(tmp_path, capsys):
    d = tmp_path / "ctl"
    assert _run(capsys, *PLANAR, "--out", str(d))[0] == 0
    before = _snapshot(d)
    assert _run(capsys, *PLANAR, "--out", str(d))[0] == 0
    assert _snapshot(d) == before  # the same bytes: nothing refused, nothing changed


@pytest.mark.parametrize("case", ["another spec", "another prefix", "generated files only", "another robot"])
def test_a_folder_of_another_controller_is_refused_naming_it(tmp_path, capsys, case):
    """One line, status 2, naming what would be overwritten; the folder is left as it was."""
    d = tmp_path / "ctl"
    assert _run(capsys, *PLANAR, "--out", str(d))[0] == 0
    if case == "generated files only":
        (d / "report.json").unlink()
    before = _snapshot(d)
    args = {"another spec": [*PLANAR[:-1], "0.003"], "another prefix": [*PLANAR, "--prefix", "arm"],
            "generated files only": [*PLANAR, "--prefix", "arm"], "another robot": B3}[case]
    code, out, err = _run(capsys, *args, "--out", str(d))
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"zetagen: error: command line: --out = '{d}': expected a folder without another controller: "), err
    assert "planar2.c, planar2.cmake, planar2.h, planar2.mk" in err and "--overwrite" in err
    why = {"another spec": "of another spec (dt 0.002 there, 0.003 here)", "another prefix": ", not arm's",
           "generated files only": "it holds planar2.c, planar2.cmake, planar2.h, planar2.mk of prefix planar2",
           "another robot": ", not bartoszewicz3's"}[case]
    assert why in err, err
    assert _snapshot(d) == before


def test_overwrite_replaces_the_other_controller_and_keeps_the_users_files(tmp_path, capsys):
    """--overwrite removes the old controller's generated files (a P.h of another prefix would otherwise stay beside
    the new one); a file zetagen did not write stays, also one named like a generated file."""
    d = tmp_path / "ctl"
    assert _run(capsys, *PLANAR, "--out", str(d))[0] == 0
    (d / "main.c").write_text("int main(void) { return 0; }\n")
    (d / "board.h").write_text("/* board.h: mine */\n")
    code, out, err = _run(capsys, *B3, "--out", str(d), "--overwrite")
    assert code == 0, err
    assert sorted(p.name for p in d.iterdir()) == ["README.md", "bartoszewicz3.c", "bartoszewicz3.cmake", "bartoszewicz3.h",
                                                   "bartoszewicz3.mk", "board.h", "main.c", "report.json"]
    assert json.loads((d / "report.json").read_text())["prefix"] == "bartoszewicz3"
    assert "removed the other controller's planar2.c, planar2.cmake, planar2.h, planar2.mk" in err


def test_a_folder_of_the_users_files_only_is_not_refused(tmp_path, capsys):
    d = tmp_path / "fw"
    d.mkdir()
    (d / "main.c").write_text("int main(void) { return 0; }\n")
    (d / "Makefile").write_text("all:\n")
    assert _run(capsys, *PLANAR, "--out", str(d))[0] == 0
    assert (d / "main.c").exists() and (d / "Makefile").exists() and (d / "planar2.h").exists()


# --- item 5: the folder's README.md ---


CASES = {"robust": B3[1:], "encoder-reference": ["bartoszewicz3", "--law", "exact", "--dt", "0.002", "--velocity-filter", "30",
                                               "--reference"],
         "fixed": ["bartoszewicz3", "--law", "adaptive", "--zeta", "2", "--scalar", "q", "--dt", "0.002"]}


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    out = {}
    for name, args in CASES.items():
        d = tmp_path_factory.mktemp(name) / "ctl"
        assert main(["generate", *args, "--out", str(d)]) == 0
        out[name] = d
    return out


def _block(text, lang):
    return re.search(rf"```{lang}\n(.*?)```", text, re.S).group(1)


def test_the_readme_is_what_a_fresh_rebuild_writes(folders):
    """Byte-identical on regeneration: verify's rebuild from report.json (a fresh model from the robot file) gives the
    same README.md, and verify's `regenerate` check compares it (it is one of the generated files)."""
    from generator.app.verify import regenerated

    for d in folders.values():
        report = json.loads((d / "report.json").read_text())
        gen = regenerated(report)[3]
        assert "README.md" in gen.files and "README.md" in report["files"]
        assert gen.files["README.md"] == (d / "README.md").read_text()


def test_the_readme_says_what_the_controller_is_and_where_it_holds(folders):
    d = folders["robust"]
    text, r = (d / "README.md").read_text(), json.loads((d / "report.json").read_text())
    assert describe(r) in text and "| T_s (`BARTOSZEWICZ3_DT`) | 0.003 s" in text
    assert "| `tau[BARTOSZEWICZ3_N]` | out: joint torques (forces) | N m |" in text
    # E_q of Eq. 42 with P_qq = 4 I: {q_e : 2 |q_e|^2 <= V_max}, so each |q_e,i| <= sqrt(V_max / 2), by hand
    radius = np.sqrt(r["error_set"]["V_max"] / 2)
    assert f"|q_e(0)| ≤ 0.2 rad" in text and f"|q_e,i| ≤ ({', '.join([f'{radius:.6g}'] * 3)})" in text
    assert "Payload: the last link's mass anywhere in 0.8–1.2 times nominal" in text
    assert f"|q̇_i| ≤ ({', '.join(['3.14159'] * 3)}) rad/s" in text  # bartoszewicz3.toml's velocity limits (pi rad/s)
    # generate runs before verify: the README points to it rather than holding its table
    assert "`zetagen verify .`" in text and "holds no verify table" in text
    fixed = (folders["fixed"] / "README.md").read_text()
    frac = json.loads((folders["fixed"] / "report.json").read_text())["fixed"]["inputs"]["q"]
    assert f"Q format BARTOSZEWICZ3_FRAC_Q = {frac}" in fixed and "sets `s->saturation` when one lay outside" in fixed


def test_the_readmes_build_lines_use_what_the_build_scripts_define(folders):
    d = folders["robust"]
    text, mk, cmake = (d / "README.md").read_text(), (d / "bartoszewicz3.mk").read_text(), (d / "bartoszewicz3.cmake").read_text()
    used = set(re.findall(r"\$\((\w+)\)", _block(text, "make")))
    assert used == {"BARTOSZEWICZ3_SRCS", "BARTOSZEWICZ3_CFLAGS", "BARTOSZEWICZ3_LDLIBS"}
    assert all(re.search(rf"^{v} :=", mk, re.M) for v in used)
    assert "target_link_libraries(my_firmware PRIVATE bartoszewicz3)" in _block(text, "cmake")
    assert "add_library(bartoszewicz3 STATIC" in cmake


@needs("gcc")
@pytest.mark.parametrize("case", list(CASES))
def test_the_readmes_firmware_loop_compiles_and_runs_against_the_controller(folders, case, tmp_path):
    """The README's C loop, as written, with the I/O functions it declares extern stubbed: strict C99 without a
    diagnostic, linked with the generated P.c, and three ticks give finite torques."""
    d = folders[case]
    loop = _block((d / "README.md").read_text(), "c")
    P, M = "bartoszewicz3", "BARTOSZEWICZ3"
    stubs = f"""
#include <math.h>
#include <stdio.h>
static int ok = 1;
void read_joints({P}_real q[{M}_N], {P}_real qd[{M}_N]) {{ int i; for (i = 0; i < {M}_N; ++i) {{ q[i] = 0; qd[i] = 0; }} }}
void read_encoders({P}_real q[{M}_N]) {{ int i; for (i = 0; i < {M}_N; ++i) {{ q[i] = 0; }} }}
void reference_at(unsigned long k, {P}_real qr[{M}_N], {P}_real qdr[{M}_N], {P}_real qddr[{M}_N])
{{ int i; (void)k; for (i = 0; i < {M}_N; ++i) {{ qr[i] = 0; qdr[i] = 0; qddr[i] = 0; }} }}
void write_torques(const {P}_real tau[{M}_N]) {{ int i; for (i = 0; i < {M}_N; ++i) {{ ok = ok && isfinite((double)tau[i]); }} }}
int main(void) {{ unsigned long k; control_init(); for (k = 0; k < 3; ++k) {{ control_tick(k); }} puts(ok ? "finite" : "not finite"); return 0; }}
"""
    src = tmp_path / "loop.c"
    src.write_text(loop + stubs)
    exe = tmp_path / "loop"
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wno-missing-prototypes"]
    r = subprocess.run(["gcc", *flags, f"-I{d}", str(src), str(d / f"{P}.c"), "-lm", "-o", str(exe)], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout == "finite\n"
    if case == "encoder-reference":
        assert f"{P}_step_encoder(&controller, q, qr, qdr, qddr, tau);" in loop and f"{P}_reference(" in loop
