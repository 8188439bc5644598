"""The formation matrix: presets against their slots (docs/paper.md), validation, generators,
error (34)-(36)."""

import json
import math
import subprocess
import sys

import pytest

from swarm import formation as fm

HEX = {1: (0, 0), 2: (-0.75, 1.30), 3: (-0.75, -1.30), 4: (-2.25, 1.30), 5: (-2.25, -1.30),
       6: (-3.00, 0)}
HEX1 = {1: (0, 0), 2: (-1.06, 1.06), 3: (-1.06, -1.06), 4: (-2.56, 1.06), 5: (-2.56, -1.06),
        6: (-3.62, 0)}
PENTA = {2: (0, 0), 3: (-1.03, -1.42), 4: (-1.03, 1.42), 5: (-2.71, -0.88), 6: (-2.71, 0.88)}


def close(slots, expected, tol=0.01):
    assert set(slots) == set(expected)
    for i, (x, y) in expected.items():
        assert slots[i] == pytest.approx((x, y), abs=tol), i


def test_preset_slots_match_paper_notes():
    close(fm.preset("hexagon").slots(), HEX)
    close(fm.preset("hex1").slots(), HEX1)
    close(fm.preset("hex2").slots(), HEX1)
    close(fm.preset("pentagon").slots(), PENTA)
    close(fm.preset("triangle").slots(), {1: (0, 0), 2: (-1.06, 1.06), 3: (-1.06, -1.06)})
    close(fm.preset("line").slots(), {1: (0, 0), 2: (0, 1.5), 3: (0, -1.5)})


def test_hexagon_is_regular_with_side_1_5():
    s = fm.preset("hexagon").slots()
    ring = [1, 2, 4, 6, 5, 3]
    for a, b in zip(ring, ring[1:] + ring[:1], strict=False):
        assert math.dist(s[a], s[b]) == pytest.approx(1.5, abs=0.01)


def test_pentagon_is_regular_with_side_1_76():
    s = fm.preset("pentagon").slots()
    ring = [2, 4, 6, 5, 3]
    for a, b in zip(ring, ring[1:] + ring[:1], strict=False):
        assert math.dist(s[a], s[b]) == pytest.approx(1.76, abs=0.01)


def test_hex3_corrected_is_hex1_without_robot_1():
    s3, s1 = fm.preset("hex3").slots(), fm.preset("hex1").slots()
    ox, oy = s1[2]
    for i in (2, 3, 4, 5, 6):
        assert s3[i] == pytest.approx((s1[i][0] - ox, s1[i][1] - oy), abs=0.01)


def test_column_corrected_has_distinct_slots():
    s = fm.preset("column").slots()
    assert len({(round(x, 3), round(y, 3)) for x, y in s.values()}) == 3


def test_row_kinds():
    f = fm.preset("hexagon")
    assert [f.rows[i].kind() for i in range(1, 7)] == ["lead", "oblique", "oblique", "column",
                                                     "line", "column"]


@pytest.mark.parametrize("rows,needle", [
    ([[0, 0, 1], [3, 0.5, 1], [2, 0.1, 1]], "row 2: leader chain has a cycle"),
    ([[0, 0, 1], [7, 0.5, 1]], "row 2: leader 7 is not in the team"),
    ([[0, 0, 1], [1, 0.5, -1]], "row 2: distance must be > 0"),
    ([[0, 0, 1], [1, float("nan"), 1]], "row 2: angle must be finite"),
    ([[0, 0, 1], [0, 0, 1]], "exactly one lead robot"),
    ([[1, 0, 1], [1, 0, 1]], "exactly one lead robot"),
    ([[0, 0, 1], [2, 0, 1]], "row 2: robot 2 cannot follow itself"),
    ([[0, 0, 1], [1, 0]], "row 2: expected [leader, dpsi, l]"),
])
def test_validation_names_the_row(rows, needle):
    with pytest.raises(fm.FormationError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        fm.from_rows(rows)


@pytest.mark.parametrize("kind", fm.GENERATORS)
@pytest.mark.parametrize("n", [1, 2, 3, 6, 11])
def test_generators_give_valid_distinct_slots(kind, n):
    f = fm.generate(kind, n, spacing=1.2)
    s = f.slots()
    assert len(s) == n and f.lead == 1
    pts = list(s.values())
    for i in range(n):
        for j in range(i + 1, n):
            assert math.dist(pts[i], pts[j]) > 1.0


def test_polygon_generator_matches_penta_shape():
    s = fm.generate("polygon", 5, spacing=1.76).slots()
    ring = sorted(s.values(), key=lambda p: math.atan2(p[1], p[0] + 1.5))
    sides = [math.dist(ring[k], ring[(k + 1) % 5]) for k in range(5)]
    assert sides == pytest.approx([1.76] * 5, abs=1e-6)


def test_from_slots_reproduces_slots():
    target = fm.preset("hex1").slots()
    f = fm.from_slots(target, lead=1)
    close(f.slots(), target, tol=1e-9)


def test_resolve_renumbers_and_scales():
    f = fm.resolve("triangle", robots=[4, 5, 6], scale=0.1)
    assert list(f.rows) == [4, 5, 6] and f.lead == 4
    assert f.rows[5].leader == 4 and f.rows[5].l == pytest.approx(0.15)


def test_formation_error_zero_in_slots_and_rotates_with_lead():
    f = fm.preset("hexagon")
    lead = (3.0, -2.0, 0.7)
    poses = {i: (x, y, 0.7) for i, (x, y) in fm.world_slots(f, lead).items()}
    assert fm.formation_error(f, poses) == pytest.approx(0.0, abs=1e-12)
    poses[6] = (poses[6][0] + 0.5, poses[6][1], 0.7)
    assert fm.formation_error(f, poses) == pytest.approx(0.5 / 5)


def test_formation_file_unknown_key(tmp_path):
    p = tmp_path / "f.toml"
    p.write_text("rows = [[0,0,1],[1,0,1]]\nrobtos = [1,2]\n")
    with pytest.raises(fm.FormationError, match="unknown key 'robtos'"):
        fm.load_file(p)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True,
                          text=True, timeout=60)


def test_cli_show_json_hexagon():
    r = run_cli("formation", "show", "hexagon", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    close({int(k): tuple(v) for k, v in d["slots"].items()}, HEX)
    assert d["rows"]["5"] == [4, pytest.approx(-math.pi / 2), 2.6]


def test_cli_hex1_hex2_same_slots():
    a = json.loads(run_cli("formation", "show", "hex1", "--json").stdout)["slots"]
    b = json.loads(run_cli("formation", "show", "hex2", "--json").stdout)["slots"]
    for k in a:
        assert a[k] == pytest.approx(b[k], abs=0.01)


@pytest.mark.parametrize("rows,needle", [
    ("[[0,0,1],[3,0.5,1],[2,0.1,1]]", "row 2"),
    ("[[0,0,1],[7,0.5,1]]", "row 2"),
    ("[[0,0,1],[1,0.5,-1]]", "row 2"),
])
def test_cli_bad_matrix_exits_2_naming_row(tmp_path, rows, needle):
    p = tmp_path / "bad.toml"
    p.write_text(f"rows = {rows}\n")
    r = run_cli("formation", "show", str(p))
    assert r.returncode == 2
    assert needle in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_list_names_presets():
    r = run_cli("formation", "list")
    assert r.returncode == 0
    for name in fm.PRESETS:
        assert name in r.stdout


# --- good formation, robot by robot (formation.row_errors, team_good) ---------------------


def test_row_slot_from_the_leaders_pose():
    # a column row 1.5 m behind a leader heading +y: the slot is 1.5 m below it
    sx, sy = fm.row_slot(fm.Row(1, 0.0, 1.5), (2.0, 3.0, math.pi / 2))
    assert (sx, sy) == pytest.approx((2.0, 1.5))
    # a line row on the left (dpsi = pi/2) of a leader heading +x
    assert fm.row_slot(fm.Row(1, math.pi / 2, 1.5), (0.0, 0.0, 0.0)) == pytest.approx((0.0, 1.5))


def test_each_follower_is_judged_on_its_own_distance():
    # S_hex2: robots 2, 3 at 1.5 m, 4, 5 at 2.77 m, 6 at 3.62 m, all following robot 1
    f = fm.preset("hex2")
    lead = (0.0, 0.0, 0.0)
    slots = {i: fm.row_slot(r, lead) for i, r in f.rows.items() if r.leader}
    poses = {1: lead, **{i: (x, y, 0.0) for i, (x, y) in slots.items()}}
    assert fm.row_errors(f, poses) == pytest.approx({i: 0.0 for i in slots}, abs=1e-12)
    assert fm.team_good(f, poses)
    # robot 6 0.3 m off: within its 10 % (0.362 m), good
    x, y = slots[6]
    assert fm.team_good(f, {**poses, 6: (x - 0.3, y, 0.0)})
    # robot 2 0.2 m off: beyond its 10 % (0.15 m), not good, though the mean error is 0.04 m,
    # well under 10 % of the median distance (0.277 m), the former rule
    x, y = slots[2]
    off = {**poses, 2: (x, y + 0.2, 0.0)}
    assert fm.row_errors(f, off)[2] == pytest.approx(0.2)
    assert fm.row_margins(f, off)[2] == pytest.approx(0.2 / 0.15)
    assert not fm.team_good(f, off)
    assert fm.formation_error(f, off) == pytest.approx(0.04) and 0.04 < 0.1 * f.spacing()


def test_the_slot_follows_the_leader_not_the_lead():
    # S_hex1: robot 4 follows robot 2 in column; robot 2 turned by 0.5 rad puts robot 4's
    # slot behind robot 2's heading, wherever the lead robot's slots say
    f = fm.preset("hex1")
    p2 = (-1.06, 1.06, 0.5)
    slot4 = (p2[0] - 1.5 * math.cos(0.5), p2[1] - 1.5 * math.sin(0.5))
    poses = {1: (0.0, 0.0, 0.0), 2: p2, 4: (*slot4, 0.5)}
    assert fm.row_errors(f, poses)[4] == pytest.approx(0.0, abs=1e-12)
    assert 4 in fm.row_errors(f, poses) and 3 not in fm.row_errors(f, poses)
    assert not fm.team_good(f, poses)  # robots 3, 5, 6 have no pose: not good
    assert not fm.team_good(fm.from_rows([[0, 0, 0.2]]), {1: (0, 0, 0)})  # no follower
