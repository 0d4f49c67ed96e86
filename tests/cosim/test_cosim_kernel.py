"""The cosim CPU kernel against schedules worked out by hand and against scheduling theory."""

import math
from fractions import Fraction

import pytest

from lpvgen.cosim.kernel import ExecutionTime, PeriodicTask, rate_monotonic, run_tasks
from lpvgen.runtime.errors import SpecError


def tasks(params, priorities=None):
    """PeriodicTask per (period, wcet), constant execution times."""
    priorities = priorities or rate_monotonic([p for p, _ in params])
    return [PeriodicTask(f"t{i + 1}", float(p), ExecutionTime("constant", float(c)), priorities[i])
            for i, (p, c) in enumerate(params)]


THREE = [(4, 1), (6, 2), (12, 3)]  # U = 5/6, hyperperiod 12

# Worked by hand (see the comments): (task, job) -> (release, start, finish).
RM_BY_HAND = {
    ("t1", 0): (0, 0, 1), ("t1", 1): (4, 4, 5), ("t1", 2): (8, 8, 9),
    ("t2", 0): (0, 1, 3), ("t2", 1): (6, 6, 8),
    # t3 runs 3-4, is preempted by t1 at 4, runs 5-6, is preempted by t2 at 6, runs 9-10.
    ("t3", 0): (0, 3, 10),
}
EDF_BY_HAND = {
    ("t1", 0): (0, 0, 1), ("t1", 1): (4, 4, 5),
    # t1's third job (deadline 12) waits for t2's second (deadline 12, released earlier).
    ("t1", 2): (8, 9, 10),
    # t2's second job (deadline 12) waits for t3 (deadline 12, released at 0): 7-9.
    ("t2", 0): (0, 1, 3), ("t2", 1): (6, 7, 9),
    # t3 runs 3-4, is preempted by t1 (deadline 8) at 4, runs 5-7.
    ("t3", 0): (0, 3, 7),
}


@pytest.mark.parametrize("policy, expected", [("fp", RM_BY_HAND), ("edf", EDF_BY_HAND)])
def test_three_tasks_over_a_hyperperiod_match_the_schedule_worked_by_hand(policy, expected):
    schedule = run_tasks(tasks(THREE), policy, horizon=12.0)
    got = {(j.task, j.index): (j.release, j.start, j.finish) for j in schedule.jobs}
    assert got == {key: tuple(float(v) for v in value) for key, value in expected.items()}
    assert not any(j.missed for j in schedule.jobs)
    busy = sum(s.end - s.start for s in schedule.segments)
    assert busy == 10.0  # 3·1 + 2·2 + 3


def test_rm_preemptions_are_segments_of_the_preempted_job():
    schedule = run_tasks(tasks(THREE), "fp", horizon=12.0)
    t3 = [(s.start, s.end) for s in schedule.segments if s.task == "t3"]
    assert t3 == [(3.0, 4.0), (5.0, 6.0), (9.0, 10.0)]
    assert schedule.of("t3")[0].preemptions == 2


def response_time_analysis(params):
    """Classic RTA (Joseph & Pandya): R = C_i + Σ_{j<i} ⌈R/T_j⌉ C_j, tasks in priority order."""
    worst = []
    for i, (_, c) in enumerate(params):
        r = Fraction(c)
        while True:
            nxt = c + sum(math.ceil(r / Fraction(t)) * cj for t, cj in params[:i])
            if nxt == r:
                break
            r = nxt
        worst.append(float(r))
    return worst


@pytest.mark.parametrize("params", [THREE, [(5, 1), (7, 1), (11, 2), (13, 3)], [(3, 1), (8, 2), (20, 4)]])
def test_fixed_priority_worst_response_times_equal_response_time_analysis(params):
    hyperperiod = math.lcm(*(p for p, _ in params))
    expected = response_time_analysis(params)
    assert all(r <= p for r, (p, _) in zip(expected, params, strict=True))  # schedulable sets
    schedule = run_tasks(tasks(params), "fp", horizon=float(hyperperiod))
    for i, r in enumerate(expected):
        jobs = schedule.of(f"t{i + 1}")
        assert len(jobs) == hyperperiod // params[i][0]
        assert max(j.response_time for j in jobs) == r


def first_demand_overflow(params, horizon):
    """Smallest absolute deadline t with dbf(t) = Σ ⌊t/T_i⌋ C_i > t (synchronous, D = T), or None."""
    deadlines = sorted({k * p for p, _ in params for k in range(1, horizon // p + 1)})
    for t in deadlines:
        if sum((t // p) * c for p, c in params) > t:
            return float(t)
    return None


@pytest.mark.parametrize("params", [[(4, 2), (6, 3), (12, 2)], [(5, 2), (7, 4), (35, 2)], [(2, 1), (3, 1), (5, 1)]])
def test_overloaded_edf_misses_its_first_deadline_where_the_demand_bound_exceeds_time(params):
    assert sum(Fraction(c, p) for p, c in params) > 1
    horizon = math.lcm(*(p for p, _ in params))
    expected = first_demand_overflow(params, horizon)
    assert expected is not None
    schedule = run_tasks(tasks(params), "edf", horizon=float(horizon), until=float(horizon))
    finished_late = [j.deadline for j in schedule.jobs if j.missed]
    # A job still running at the horizon with its deadline passed has missed too.
    done = {(j.task, j.index) for j in schedule.jobs}
    released = [(t.name, k, (k + 1) * t.period) for t in tasks(params) for k in range(int(horizon // t.period))]
    unfinished_late = [d for name, k, d in released if (name, k) not in done and d <= horizon]
    assert min(finished_late + unfinished_late) == expected


def test_edf_meets_every_deadline_at_full_utilisation():
    params = [(4, 2), (6, 3)]  # U = 1 exactly
    schedule = run_tasks(tasks(params), "edf", horizon=12.0)
    assert len(schedule.jobs) == 5 and not any(j.missed for j in schedule.jobs)
    assert sum(s.end - s.start for s in schedule.segments) == 12.0


def test_fixed_priority_needs_a_priority_per_task():
    with pytest.raises(SpecError, match="priority"):
        run_tasks([PeriodicTask("a", 1.0, ExecutionTime("constant", 0.1))], "fp", 1.0)


def test_seeded_execution_times_repeat_and_stay_in_their_bounds():
    task = PeriodicTask("a", 1.0, ExecutionTime("uniform", 0.5, bcet=0.2))
    first = [j.demand for j in run_tasks([task], "edf", 50.0, seed=3).jobs]
    again = [j.demand for j in run_tasks([task], "edf", 50.0, seed=3).jobs]
    other = [j.demand for j in run_tasks([task], "edf", 50.0, seed=4).jobs]
    assert first == again and first != other
    assert min(first) >= 0.2 and max(first) <= 0.5
    lognormal = PeriodicTask("b", 1.0, ExecutionTime("lognormal", 0.5, median=0.2, sigma=0.5))
    demands = [j.demand for j in run_tasks([lognormal], "edf", 400.0, seed=1).jobs]
    assert max(demands) <= 0.5
    median = sorted(demands)[len(demands) // 2]
    assert abs(median - 0.2) < 0.03  # the median of the unclipped part is 0.2


def test_a_huge_lognormal_sigma_is_clipped_at_wcet_not_an_overflow():
    """``sigma = 1e300`` (the scenario now refuses it) gave OverflowError in math.exp."""
    import math

    import numpy as np

    from lpvgen.cosim.kernel import ExecutionTime

    rng = np.random.default_rng(0)
    draws = [ExecutionTime("lognormal", 0.004, None, None, 1e300).sample(rng) for _ in range(50)]
    assert all(d == 0.004 or 0.0 <= d < 0.004 for d in draws) and all(math.isfinite(d) for d in draws)
    assert 0.004 in draws  # half the normal draws are positive: clipped
