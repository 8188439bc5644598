"""`swarm chaos`'s schedule (tools/chaos_plan.py) and its bad input: drawn in rounds from a
seed, read from a file, every mistake one line and exit 2 before any process starts."""

from __future__ import annotations

import subprocess
from collections import Counter

import pytest

from swarm.errors import InputError
from tests.helpers import swarm
from tools import chaos_plan as plan

ALL = list(plan.KINDS)


def test_a_drawn_schedule_has_every_kind_about_equally_often_and_resume_after_freeze():
    faults = plan.draw(7, 10.0, 1800.0, ALL)
    n = Counter(f.kind for f in faults)
    assert len(faults) == len(range(15, 1791, 10))
    assert set(n) == set(ALL) and min(n.values()) >= 17, n
    frozen = 0
    for f in faults:  # never a resume with nothing frozen
        frozen += {"freeze": 1, "resume": -1}.get(f.kind, 0)
        assert frozen in (0, 1), f
    assert plan.draw(7, 10.0, 1800.0, ALL) == faults  # the seed fixes it
    assert plan.draw(8, 10.0, 1800.0, ALL) != faults


def test_radio_bursts_become_the_runs_outages():
    faults = [plan.Fault(20.0, "radio-burst"), plan.Fault(30.0, "kill"), plan.Fault(40, "radio-burst")]
    assert plan.radio_outages(faults) == "20-23,40-43"
    assert plan.radio_outages(faults[1:2]) is None


def test_a_schedule_file_as_lines_or_json(tmp_path):
    p = tmp_path / "s.txt"
    p.write_text("# t kind\n30 kill\n12.5 freeze  # first\n\n40 resume\n")
    assert plan.read(p, 60) == [plan.Fault(12.5, "freeze"), plan.Fault(30, "kill"),
                                plan.Fault(40, "resume")]
    j = tmp_path / "s.json"
    j.write_text('[{"at": 5, "kind": "router"}]')
    assert plan.read(j, 60) == [plan.Fault(5.0, "router")]


@pytest.mark.parametrize("text, says", [
    ("30 explode\n", "unknown kind 'explode'"),
    ("soon kill\n", "time 'soon'"),
    ("90 kill\n", "not in [0, 60)"),
    ("30 kill now\n", "expected 'T KIND'"),
    ('[{"at": 1}]', "expected {"),
    ("# nothing\n", "no faults"),
])
def test_a_bad_schedule_file_is_one_line(tmp_path, text, says):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(InputError, match=None) as e:
        plan.read(p, 60)
    assert says in str(e.value)


@pytest.mark.parametrize("args, says", [
    (["--faults", "kill,explode"], "--faults: unknown kind 'explode'"),
    (["--faults", "resume"], "resume needs freeze"),
    (["--every", "1s"], "--every: at least 2 s"),
    (["--every", "often"], "--every: expected a time"),
    (["--clock", "lockstep"], "--clock: swarm chaos runs in realtime"),
    (["--schedule", "/nonexistent/s.txt"], "--schedule: cannot read"),
    (["--radio-outages", "5-2"], "--radio-outages[0]: expected 0 <= t0 < t1"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, says):
    r = subprocess.run(swarm("chaos", "--duration", "60", "--out", str(tmp_path / "o"), *args),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], r.stderr
    assert not (tmp_path / "o").exists()  # nothing started, nothing written

