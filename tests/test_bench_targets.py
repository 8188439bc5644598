"""The targets summary of `swarm bench`: each verdict follows from the figures it is given."""

from __future__ import annotations

from tools import bench_targets


def run(rate=None, startup=None, rss=None, pss=None, ticks=None, late=None, p99=None):
    r = {"processes": {"robot": {"rss_mb_max": rss, "pss_mb_max": pss}}}
    if rate is not None:
        r["window_tick_rate"] = rate
    if startup is not None:
        r["startup_s"] = startup
    if ticks is not None:
        r["world"] = {"ticks": ticks, "late_ticks": late, "latency_p99_ms": p99}
    return r


def verdicts(res):
    return {row["target"].split(":")[0]: row["met"] for row in bench_targets.evaluate(res)}


def test_a_fast_small_swarm_meets_what_it_measures():
    res = {"lockstep": {"6": run(650, 1.5, 38, 20), "24": run(210, 3.0, 39, 21)},
           "realtime": {"100": run(ticks=500, late=2, p99=9.0, rss=39)},
           "micro": {"world_step_20_obstacles": {"100": {"step_us": 1500}}}}
    v = verdicts(res)
    assert v["lockstep N = 6"] and v["lockstep N = 24"]
    assert v["lockstep"]  # 24 x 210 is more than 6 x 650
    assert v["realtime 50 Hz"] and v["memory"] and v["world step, 100 robots and 20 obstacles"]
    assert v["start-up, N = 6, to the first tick"]


def test_the_figures_of_a_slow_swarm_miss():
    res = {"lockstep": {"6": run(206, 2.4, 51, 24), "24": run(20, 5.0, 51, 24)},
           "realtime": {"12": run(ticks=500, late=0, p99=7.5, rss=51),
                        "24": run(ticks=500, late=1, p99=13.9, rss=51),
                        "48": run(ticks=500, late=400, p99=100, rss=51)},
           "micro": {"world_step_20_obstacles": {"100": {"step_us": 2500}}}}
    v = verdicts(res)
    assert v["lockstep N = 6"] is False and v["lockstep N = 24"] is False
    assert v["lockstep"] is False  # 24 x 20 = 480 is far below 6 x 206 = 1236
    assert v["realtime 50 Hz"] is False and v["memory"] is False
    assert v["world step, 100 robots and 20 obstacles"] is False
    assert v["start-up, N = 6, to the first tick"] is False
    realtime = next(r for r in bench_targets.evaluate(res) if r["target"].startswith("realtime"))
    assert "largest N held: 12" in realtime["measured"]


def test_sections_not_run_are_not_measured_not_missed():
    rows = bench_targets.evaluate({"micro": {"world_step_20_obstacles": {"100": {"step_us": 900}}}})
    assert [r["met"] for r in rows].count(True) == 1
    assert all(r["measured"] == "not measured" for r in rows if r["met"] is None)
    assert len([r for r in rows if r["met"] is None]) == len(rows) - 1
    assert any("not measured" in line and line.rstrip().endswith("-")
               for line in bench_targets.lines({}))


def test_the_engine_targets_follow_the_whole_commands():
    fast = {"engine": {"ratio_wall": 3.2, "ratio_cpu": 3.0, "ratio_wall_20": 3.1,
                       "ratio_cpu_20": 3.0,
                       "inproc_100_obstacles": {"ticks_per_s": 1510.0},
                       "inproc_1000": {"ticks_per_s": 30.0, "running_ticks_per_s": 51.0},
                       "distributed_readme": {"ticks_per_s": 520.0}},
            "realtime": {"48": run(ticks=3000, late=10, p99=15.0)}}
    v = verdicts(fast)
    assert v["inproc N = 6"] and v["inproc N = 20"] and v["inproc, 100 robots and 20 obstacles"]
    assert v["inproc, 1000 robots"]  # by its rate while running, not the whole command's
    assert v["the README's lockstep command, whole"] and v["realtime 50 Hz, 48 robots"]
    slow = {"engine": {"ratio_wall": 1.1, "ratio_cpu": 1.0, "ratio_wall_20": 3.5,
                       "ratio_cpu_20": 2.9,
                       "inproc_100_obstacles": {"ticks_per_s": 499.0},
                       "inproc_1000": {"ticks_per_s": 40.0, "running_ticks_per_s": 43.6},
                       "distributed_readme": {"ticks_per_s": 300.0}},
            "realtime": {"48": run(ticks=3000, late=345, p99=27.0)}}
    v = verdicts(slow)
    assert v["inproc N = 6"] is False and v["inproc, 100 robots and 20 obstacles"] is False
    assert v["inproc N = 20"] and v["inproc, 1000 robots"] is False
    assert v["the README's lockstep command, whole"] is False and v["realtime 50 Hz, 48 robots"] is False
    assert verdicts({})["inproc N = 6"] is None and verdicts({})["inproc, 1000 robots"] is None
