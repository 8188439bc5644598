"""The tick course (swarm/tick_course.py) that the supervisor and the launcher's progress line
hold truth to: junk with far-future or past ticks never shuts out the world's samples."""

from __future__ import annotations

from swarm.tick_course import AHEAD, TickCourse


def walk(course: TickCourse, ticks) -> list[int]:
    taken = []
    for t in ticks:
        if course.fits(t):
            course.take(t)
            taken.append(t)
    return taken


def test_lockstep_takes_a_first_tick_near_0_and_refuses_junk_after_it():
    c = TickCourse(lockstep=True)
    assert walk(c, [0, 10**12, 1, -1, 2, 2, 1, 3, 3 + AHEAD + 1, 4]) == [0, 1, 2, 3, 4]


def test_lockstep_refuses_a_far_first_tick_until_the_next_follows_it():
    c = TickCourse(lockstep=True)
    assert walk(c, [10**12, 10**12, 10**12]) == []  # junk repeating one tick
    assert walk(c, [7000, 7001, 7002]) == [7001, 7002]  # a world joined at tick 7000


def test_realtime_confirms_an_unexpected_tick_only_by_the_next():
    c = TickCourse(lockstep=False)
    assert walk(c, [500, 10**12, 501, 502]) == [502]  # 501 confirms nothing after junk
    assert walk(c, [503, 10**12, 2, 504]) == [503, 504]
    assert walk(c, [0, 1, 2]) == [1, 2]  # a new world from 0: confirmed by its next
    scatter = TickCourse(lockstep=False, follows=50)
    assert walk(scatter, [10**9, 5, 10**9 + 7, 3]) == []
