"""The scheduler and the ground checker of the search, on hand-timed happenings."""

from __future__ import annotations

import pytest
from test_search import LOCK, LOCK_PROBLEM, _task

from planner.ground import ground
from planner.pddl import parse_domain, parse_problem
from planner.plan import Plan, Step
from planner.search import plan
from planner.search.schedule import Happening, ceil_ms, check, compress, happenings_of
from planner.validate import validate


@pytest.fixture(scope="module")
def lock():
    d = parse_domain(LOCK, "lock.pddl")
    p = parse_problem(LOCK_PROBLEM, "p.pddl", d)
    return d, p, ground(d, p)


def _ix(task, name, x):
    return task.action_index[(name, (x,))].index


def _run(task, *items):
    """Happenings of (name, object, start, duration) durative steps."""
    out = []
    for name, x, t, d in items:
        i = _ix(task, name, x)
        out += [Happening("start", i, t, d), Happening("end", i, t + d, d)]
    return out


def test_compress_moves_independent_steps_to_the_start_and_keeps_the_lock_order(lock):
    _, _, task = lock
    late = _run(task, ("solo", "a", 0.0, 3.0), ("solo", "b", 10.0, 3.0))
    times = [h.time for h in compress(task, late)]
    # solo b needs the lock solo a gives back at 3: EPSILON later, on the 1 ms grid
    assert times == pytest.approx([0.0, 3.0, 3.001, 6.001])
    free = _run(task, ("solo", "a", 0.0, 3.0), ("team", "b", 7.0, 4.0))
    assert [h.time for h in compress(task, free)] == pytest.approx([0.0, 3.0, 0.0, 4.0])
    # from a later now, nothing starts before it
    assert [h.time for h in compress(task, free, now=2.5)] == pytest.approx([2.5, 5.5, 2.5, 6.5])
    assert [(h.kind, h.action, h.duration) for h in compress(task, free)] == [
        (h.kind, h.action, h.duration) for h in free]


def test_ceil_ms_rounds_up_to_the_grid_but_not_on_it():
    assert ceil_ms(3.0) == 3.0 and ceil_ms(3.0004) == 3.001 and ceil_ms(2.9999999999) == 3.0


def test_check_names_what_is_wrong(lock):
    _, _, task = lock
    good = _run(task, ("solo", "a", 0.0, 3.0), ("team", "b", 0.0, 4.0))
    assert check(task, good) is None
    sa = _ix(task, "solo", "a")
    cases = [
        (_run(task, ("solo", "a", 0.0, 3.0), ("solo", "b", 3.0, 3.0)), "interferes with"),
        (_run(task, ("solo", "a", 0.0, 2.0), ("team", "b", 0.0, 4.0)), "duration 2.0 outside [3.0, 3.0]"),
        ([Happening("start", sa, 0.0, 3.0), Happening("end", sa, 3.5, 3.0)]
         + _run(task, ("team", "b", 0.0, 4.0)), "not at its start + duration"),
        (_run(task, ("solo", "a", 0.0, 3.0)), "goal not reached"),
        (_run(task, ("team", "b", 0.0, 4.0))[:1] + _run(task, ("solo", "a", 0.0, 3.0)),
         "actions still running at the end"),
        ([Happening("start", sa, 0.0, 3.0), Happening("start", sa, 1.0, 3.0)], "while already running"),
        (_run(task, ("solo", "a", 0.0, 3.0), ("solo", "b", 1.0, 3.0)), "start condition fails"),
    ]
    for seq, words in cases:
        failure = check(task, seq)
        assert failure is not None and words in failure, (words, failure)


def test_happenings_of_instantaneous_and_durative_steps():
    domain = parse_domain("""(define (domain mix) (:requirements :durative-actions)
     (:predicates (lit) (done))
     (:action light :parameters () :precondition (not (lit)) :effect (lit))
     (:durative-action work :parameters () :duration (= ?duration 2)
      :condition (over all (lit)) :effect (at end (done))))""", "mix.pddl")
    problem = parse_problem("(define (problem p) (:domain mix) (:init) (:goal (done)))",
                            "p.pddl", domain)
    task = ground(domain, problem)
    light, work = task.action_index[("light", ())].index, task.action_index[("work", ())].index
    steps = Plan([Step(0.0, "light", (), None), Step(0.001, "work", (), 2.0)])
    seq = happenings_of(task, steps)
    assert seq == [Happening("inst", light, 0.0, 0.0), Happening("start", work, 0.001, 2.0),
                   Happening("end", work, 2.001, 2.0)]
    assert check(task, seq) is None
    found = plan(task, time_limit=5)
    assert [(s.name, s.duration) for s in found.steps] == [("light", None), ("work", 2.0)]
    assert validate(domain, problem, found).valid
    with pytest.raises(ValueError, match=r"unknown ground action \(fly a\)"):
        happenings_of(task, Plan([Step(0.0, "fly", ("a",), 1.0)]))


def test_search_statistics_of_a_fixed_problem_are_reproducible():
    # the search is deterministic: the same problem costs the same nodes every time
    first = plan(_task(), time_limit=10).stats
    assert {k: first[k] for k in ("makespan", "expanded", "evaluated", "generated", "steps")} == {
        "makespan": 85.006, "expanded": 19, "evaluated": 19, "generated": 19, "steps": 7}
    again = plan(_task(), time_limit=10).stats
    assert {k: again[k] for k in ("expanded", "evaluated", "generated")} == {
        k: first[k] for k in ("expanded", "evaluated", "generated")}


def test_plans_of_the_search_pass_the_independent_validator(lock):
    d, p, task = lock
    found = plan(task, time_limit=5)
    result = validate(d, p, found)
    assert result.valid, result.failure
    assert result.makespan == pytest.approx(found.makespan) == pytest.approx(4.0)
