"""Bad robot files: each raises one `InputError` naming the file, the field, the value and what was expected.

Every test starts from BASE, a valid 2-joint arm (joint 1: standard DH + pseudo-inertia,
joint 2: origin + axis + com/inertia), breaks exactly one thing, and checks the whole
"<source>: <field> = <value>: expected <what>" line.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import generator

REPO = Path(__file__).resolve().parents[1]

# Joint 1 pseudo-inertia: m = 4, h = m c = [-1, 0, 0], Sigma = diag(0.34, 0.001, 0.001);
# Sigma - h h^T / m = diag(0.09, 0.001, 0.001) > 0, so J is positive definite.
# Joint 2: a uniform 1 m / 1 kg rod about its centre of mass (0.001 + 0.0833 >= 0.0833).
BASE = """\
name = "arm2"
description = "test arm"
gravity = [0.0, 0.0, -9.81]
viscous_friction = [0.1, 0.2]

[[joints]]
name = "j1"
type = "revolute"
dh = { a = 0.5, alpha = 0.0, d = 0.1, theta = 0.0 }
limits = { position = [-3.0, 3.0], velocity = 2.0, acceleration = 10.0 }
armature = 0.01
link = { mass = 4.0, first_moment = [-1.0, 0.0, 0.0], second_moment = [0.34, 0.001, 0.001] }

[[joints]]
name = "j2"
type = "revolute"
origin = { xyz = [0.5, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }
axis = [0.0, 0.0, 1.0]
limits = { position = [-2.0, 2.0], velocity = 3.0, acceleration = 20.0 }
link = { mass = 1.0, com = [0.5, 0.0, 0.0], inertia = [0.001, 0.0833, 0.0833, 0.0, 0.0, 0.0] }
"""

J1_DH = "dh = { a = 0.5, alpha = 0.0, d = 0.1, theta = 0.0 }"
J1_LIMITS = "limits = { position = [-3.0, 3.0], velocity = 2.0, acceleration = 10.0 }\n"
J1_LINK = "link = { mass = 4.0, first_moment = [-1.0, 0.0, 0.0], second_moment = [0.34, 0.001, 0.001] }"
J2_LIMITS = "limits = { position = [-2.0, 2.0], velocity = 3.0, acceleration = 20.0 }"
J2_LINK = "link = { mass = 1.0, com = [0.5, 0.0, 0.0], inertia = [0.001, 0.0833, 0.0833, 0.0, 0.0, 0.0] }"


def edit(old: str, new: str, base: str = BASE) -> str:
    """BASE with the one occurrence of `old` replaced by `new`."""
    assert base.count(old) == 1, f"not exactly one {old!r} in the base document"
    return base.replace(old, new)


def write(tmp_path: Path, text: str, name: str = "arm.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def expect_error(path: Path, field: str, value: str, expected: str) -> generator.InputError:
    """load_robot(path) raises InputError "<path>: <field> = <value>: expected ...<expected>..."."""
    with pytest.raises(generator.InputError) as info:
        generator.load_robot(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {field} = {value}: expected "), msg
    assert expected in msg.split(": expected ", 1)[1], msg
    assert "\n" not in msg, msg
    assert info.value.source == str(path)
    assert info.value.field == field
    return info.value


def test_base_document_is_valid(tmp_path):
    robot = generator.load_robot(write(tmp_path, BASE))
    assert robot.n == 2
    assert robot.joint_names == ["j1", "j2"]
    np.testing.assert_allclose(robot.viscous_friction, np.diag([0.1, 0.2]))


# 1
def test_nan_in_dh_parameter(tmp_path):
    path = write(tmp_path, edit(J1_DH, "dh = { a = nan, alpha = 0.0, d = 0.1, theta = 0.0 }"))
    expect_error(path, "joints[1].dh.a", "nan", "a finite number")


# 2
def test_infinite_gravity(tmp_path):
    path = write(tmp_path, edit("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -inf]"))
    expect_error(path, "gravity[2]", "-inf", "a finite number")


# 3
def test_gravity_with_two_entries(tmp_path):
    path = write(tmp_path, edit("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, -9.81]"))
    expect_error(path, "gravity", "[0.0, -9.81]", "a list of 3 numbers")


# 4
def test_viscous_friction_matrix_of_wrong_size(tmp_path):
    bad = "viscous_friction = [[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]]"
    path = write(tmp_path, edit("viscous_friction = [0.1, 0.2]", bad))
    expect_error(
        path,
        "viscous_friction",
        "[[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]]",
        "a list of 2 numbers (the diagonal) or 2 rows of 2 numbers",
    )


def test_viscous_friction_rows_of_wrong_length(tmp_path):
    bad = "viscous_friction = [[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]]"
    path = write(tmp_path, edit("viscous_friction = [0.1, 0.2]", bad))
    expect_error(path, "viscous_friction[0]", "[0.1, 0.0, 0.0]", "a list of 2 numbers")


def test_viscous_friction_diagonal_of_wrong_length(tmp_path):
    path = write(tmp_path, edit("viscous_friction = [0.1, 0.2]", "viscous_friction = [0.1, 0.2, 0.3]"))
    expect_error(path, "viscous_friction", "[0.1, 0.2, 0.3]", "a list of 2 numbers (the diagonal)")


# 5
def test_missing_joint_limits(tmp_path):
    path = write(tmp_path, edit(J1_LIMITS, ""))
    expect_error(path, "joints[1].limits", "'(missing)'", "this required field")


def test_missing_link_mass(tmp_path):
    no_mass = "link = { com = [0.5, 0.0, 0.0], inertia = [0.001, 0.0833, 0.0833, 0.0, 0.0, 0.0] }"
    path = write(tmp_path, edit(J2_LINK, no_mass))
    expect_error(path, "joints[2].link.mass", "'(missing)'", "this required field")


# 6
def test_unknown_joint_type(tmp_path):
    text = BASE.replace('type = "revolute"', 'type = "spherical"', 1)
    path = write(tmp_path, text)
    expect_error(path, "joints[1].type", "'spherical'", '"revolute" or "prismatic"')


# 7
@pytest.mark.parametrize("mass, shown", [("0.0", "0.0"), ("0", "0.0"), ("-1.5", "-1.5")])
def test_non_positive_mass_on_moving_link(tmp_path, mass, shown):
    path = write(tmp_path, edit("link = { mass = 1.0,", f"link = {{ mass = {mass},"))
    expect_error(path, "joints[2].link.mass", shown, "a positive mass (kg) on a moving link")


# 8
def test_pseudo_inertia_not_positive_definite(tmp_path):
    # 0.2 < h_x^2 / m = 0.25: the second moment is too small for the first moment.
    path = write(tmp_path, edit("second_moment = [0.34, 0.001, 0.001]", "second_moment = [0.2, 0.001, 0.001]"))
    expect_error(path, "joints[1].link.second_moment", "[0.2, 0.001, 0.001]", "a positive definite pseudo-inertia")


# 9
def test_inertia_violating_triangle_inequality(tmp_path):
    # principal moments 0.001, 0.01, 0.0833: 0.001 + 0.01 < 0.0833
    bad = "inertia = [0.001, 0.01, 0.0833, 0.0, 0.0, 0.0]"
    path = write(tmp_path, edit("inertia = [0.001, 0.0833, 0.0833, 0.0, 0.0, 0.0]", bad))
    expect_error(path, "joints[2].link.inertia", "[0.001, 0.01, 0.0833, 0.0, 0.0, 0.0]", "triangle inequality")


# 10
def test_duplicate_joint_names(tmp_path):
    path = write(tmp_path, edit('name = "j2"', 'name = "j1"'))
    expect_error(path, "joints[2].name", "'j1'", "a name not already used by joints[1]")


# 11
def test_unknown_field_typo(tmp_path):
    path = write(tmp_path, edit("link = { mass = 1.0,", "link = { masss = 1.0,"))
    err = expect_error(path, "joints[2].link.masss", "1.0", "no such field; allowed: ")
    assert "mass" in err.expected.split("allowed: ", 1)[1].split(", ")


# 12
def test_toml_syntax_error(tmp_path):
    path = write(tmp_path, edit('description = "test arm"', 'description "test arm"'))
    with pytest.raises(generator.InputError) as info:
        generator.load_robot(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: (syntax) = "), msg
    assert "Expected '=' after a key" in msg, msg
    assert "line 2" in msg, msg
    assert msg.endswith(": expected valid TOML"), msg
    assert "\n" not in msg


# 13
def test_joint_with_both_dh_and_origin(tmp_path):
    path = write(tmp_path, edit('name = "j2"\n', 'name = "j2"\n' + J1_DH + "\n"))
    expect_error(path, "joints[2]", "['dh', 'origin']", "exactly one of dh, mdh or origin")


# 14
@pytest.mark.parametrize("position", ["[2.0, 2.0]", "[2.0, -2.0]"])
def test_position_limits_lower_not_below_upper(tmp_path, position):
    path = write(tmp_path, edit("position = [-2.0, 2.0]", f"position = {position}"))
    expect_error(path, "joints[2].limits.position", position, "[lower, upper] with lower < upper")


# 15
@pytest.mark.parametrize("velocity", ["0.0", "-3.0"])
def test_non_positive_velocity_limit(tmp_path, velocity):
    path = write(tmp_path, edit("velocity = 3.0", f"velocity = {velocity}"))
    expect_error(path, "joints[2].limits.velocity", velocity, "a positive number")


# 16
def test_negative_armature(tmp_path):
    path = write(tmp_path, edit("armature = 0.01", "armature = -0.01"))
    expect_error(path, "joints[1].armature", "-0.01", "a number >= 0")


# 17
def test_accept_nonphysical_lets_published_link_through(tmp_path):
    bad = (
        "link = { mass = 0.0, com = [0.5, 0.0, 0.0], inertia = [0.001, 0.01, 0.0833, 0.0, 0.0, 0.0],"
        ' accept_nonphysical = "published values, kept to match the reference" }'
    )
    path = write(tmp_path, edit(J2_LINK, bad))
    robot = generator.load_robot(path)
    assert robot.n == 2
    assert robot.links[1].mass == 0.0


def test_accept_nonphysical_is_still_needed(tmp_path):
    # the same published link without the reason is rejected (mass first)
    bad = "link = { mass = 0.0, com = [0.5, 0.0, 0.0], inertia = [0.001, 0.01, 0.0833, 0.0, 0.0, 0.0] }"
    path = write(tmp_path, edit(J2_LINK, bad))
    expect_error(path, "joints[2].link.mass", "0.0", "a positive mass")


# (the message collapses runs of whitespace inside the shown value, so "   " is shown as ' ')
@pytest.mark.parametrize("reason, shown", [('""', "''"), ('"   "', "' '"), ("true", "True")])
def test_accept_nonphysical_empty_reason_rejected(tmp_path, reason, shown):
    bad = (
        "link = { mass = 0.0, com = [0.5, 0.0, 0.0], inertia = [0.001, 0.01, 0.0833, 0.0, 0.0, 0.0],"
        f" accept_nonphysical = {reason} }}"
    )
    path = write(tmp_path, edit(J2_LINK, bad))
    expect_error(path, "joints[2].link.accept_nonphysical", shown, "a non-empty string")


# 18
def test_non_symmetric_viscous_friction(tmp_path):
    bad = "viscous_friction = [[0.1, 0.05], [0.0, 0.2]]"
    path = write(tmp_path, edit("viscous_friction = [0.1, 0.2]", bad))
    expect_error(path, "viscous_friction", "[[0.1, 0.05], [0.0, 0.2]]", "a symmetric matrix")


# names: `name` is the C prefix and joint names become C identifiers, so a trailing
# newline (which `re.match(r"...$")` lets through) must be rejected too
def test_robot_name_with_trailing_newline_rejected(tmp_path):
    path = write(tmp_path, edit('name = "arm2"', 'name = "arm2\\n"'))
    expect_error(path, "name", "'arm2\\n'", "an identifier")


def test_joint_name_with_trailing_newline_rejected(tmp_path):
    path = write(tmp_path, edit('name = "j2"', 'name = "j2\\n"'))
    expect_error(path, "joints[2].name", "'j2\\n'", "an identifier")


# ---- the message is one line, whatever the bad value held

SINGLE_LINE_CASES = {
    "syntax": edit('description = "test arm"', 'description "test arm"'),
    "multiline_string_value": edit("link = { mass = 1.0,", 'link = { masss = """one\ntwo\nthree""",'),
    "multiline_name": edit('name = "j2"', 'name = "j\\n2"'),
    "long_matrix": edit("viscous_friction = [0.1, 0.2]", "viscous_friction = [" + ", ".join(["[0.1, 0.0]"] * 40) + "]"),
    "missing": edit(J1_LIMITS, ""),
}


@pytest.mark.parametrize("case", sorted(SINGLE_LINE_CASES))
def test_message_is_a_single_line(tmp_path, case):
    path = write(tmp_path, SINGLE_LINE_CASES[case])
    with pytest.raises(generator.InputError) as info:
        generator.load_robot(path)
    msg = str(info.value)
    assert "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(f"{path}: "), msg
    assert ": expected " in msg, msg


# ---- the command line


def run_inspect(target: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "generator", "inspect", target],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )


def assert_one_error_line(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert proc.stderr == lines[0] + "\n", repr(proc.stderr)
    assert lines[0].startswith("zetagen: error: "), proc.stderr
    assert proc.stdout == "", proc.stdout
    return lines[0]


def test_cli_bad_robot_file_exits_2_with_one_line(tmp_path):
    path = write(tmp_path, edit("link = { mass = 1.0,", "link = { mass = -1.0,"), name="broken_arm.toml")
    line = assert_one_error_line(run_inspect(str(path)))
    assert "broken_arm.toml" in line
    assert str(path) in line
    assert "joints[2].link.mass = -1.0: expected a positive mass" in line


def test_cli_nonexistent_path_exits_2_with_one_line(tmp_path):
    path = tmp_path / "no_such_robot.toml"
    line = assert_one_error_line(run_inspect(str(path)))
    assert "no_such_robot.toml" in line
    assert line.startswith(f"zetagen: error: {path}: robot = "), line
    assert f"expected an existing robot .toml file (no such file: {path}) or a shipped name (" in line, line


@pytest.mark.parametrize("name, expected", [
    ("pumaa", "expected a shipped name (bartoszewicz3, panda, planar2, puma560, puma560_3, ur5) or a robot .toml file "
              "(no such shipped robot or file: pumaa)"),
    (".", "expected a robot .toml file (this is a folder)"),
])
def test_cli_unknown_robot_name_or_a_folder_says_which(name, expected):
    """A bare name that is neither shipped nor a file is taken as a misspelt shipped name (those come first);
    a folder is named as one (not "no such file")."""
    from generator.robot import shipped_robots

    assert ", ".join(shipped_robots()) == "bartoszewicz3, panda, planar2, puma560, puma560_3, ur5"  # the list above
    line = assert_one_error_line(run_inspect(name))  # from the repository: "." is a folder
    assert line.endswith(expected), line


@pytest.mark.parametrize("limits, value, expected", [
    ("[-3.0, 1e300]", "[-3.0, 1e+300]", "limits within +-1000 rad"),
    ("[-1001.0, 3.0]", "[-1001.0, 3.0]", "limits within +-1000 rad"),
])
def test_position_limits_of_no_arm_are_refused(tmp_path, limits, value, expected):
    """Joint ranges beyond 1000 rad (159 turns) or 1000 m are refused: the box searches take q over them."""
    path = write(tmp_path, edit(J1_LIMITS, J1_LIMITS.replace("[-3.0, 3.0]", limits)))
    expect_error(path, "joints[1].limits.position", value, expected)
    ok = write(tmp_path, edit(J1_LIMITS, J1_LIMITS.replace("[-3.0, 3.0]", "[-1000.0, 1000.0]")), "ok.toml")
    assert generator.load_robot(ok).position_limits[0].tolist() == [-1000.0, 1000.0]
