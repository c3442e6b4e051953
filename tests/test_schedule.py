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
        (_run(task, ("solo", "a", 0.0, 3.5), ("team", "b", 0.0, 4.0)), "duration 3.5 outside [3.0, 3.0]"),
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
    # the search is deterministic: the same problem costs the same nodes every time (the
    # sequential climb: one node per action; the temporal EHC took 19, a start and an end each)
    first = plan(_task(), time_limit=10).stats
    assert {k: first[k] for k in ("makespan", "expanded", "evaluated", "generated", "steps")} == {
        "makespan": 85.006, "expanded": 10, "evaluated": 10, "generated": 10, "steps": 7}
    again = plan(_task(), time_limit=10).stats
    assert {k: again[k] for k in ("expanded", "evaluated", "generated")} == {
        k: first[k] for k in ("expanded", "evaluated", "generated")}


def test_plans_of_the_search_pass_the_independent_validator(lock):
    d, p, task = lock
    found = plan(task, time_limit=5)
    result = validate(d, p, found)
    assert result.valid, result.failure
    assert result.makespan == pytest.approx(found.makespan) == pytest.approx(4.0)


def test_best_first_search_is_reproducible_and_proves_a_bound_unreachable():
    import time

    from test_search import WATCH, WATCH_PROBLEM

    from planner.search.search import Searcher, _extract, _root

    def eager(task, bound=float("inf")):
        s = Searcher(task)
        root, _ = _root(task, None)
        goal, exhausted = s.eager(root, time.monotonic() + 20, bound=bound)
        return goal, exhausted, (s.expanded, s.evaluated, s.generated)

    goal, exhausted, counts = eager(_task())
    # the same problem, the same nodes: ties broken by insertion order, queues alternated
    assert goal.time == pytest.approx(95.008) and not exhausted and counts == (16, 61, 79)
    assert len(_extract(goal)) == 16
    lock = ground(parse_domain(LOCK, "l.pddl"),
                  parse_problem(LOCK_PROBLEM, "p.pddl", parse_domain(LOCK, "l.pddl")))
    goal, exhausted, counts = eager(lock)
    assert goal.time == pytest.approx(4.0) and counts == (4, 10, 10)
    # nothing ends before 4 - 1 ms: the bounded search runs out of nodes and says so
    goal, exhausted, counts = eager(lock, bound=4.0 - 0.001)
    assert goal is None and exhausted and counts == (1, 5, 4)
    d = parse_domain(WATCH, "w.pddl")
    watch = ground(d, parse_problem(WATCH_PROBLEM, "p.pddl", d))
    goal, exhausted, counts = eager(watch)
    assert goal.time == pytest.approx(10.001) and counts == (4, 8, 14)


def test_check_uses_the_given_state_and_running_invariants():
    from test_search import WATCH, WATCH_PROBLEM

    d = parse_domain(WATCH, "w.pddl")
    watch = ground(d, parse_problem(WATCH_PROBLEM, "p.pddl", d))
    look = watch.action_index[("look", ("w1",))].index
    go = watch.action_index[("go", ("w1", "w2"))].index
    overlap = [Happening("start", look, 0.0, 5.0), Happening("start", go, 0.001, 5.0),
               Happening("end", look, 5.0, 5.0), Happening("end", go, 5.001, 5.0)]
    failure = check(watch, overlap)
    assert failure is not None and "(look w1) over-all condition broken at 0.001" in failure
    # the mini squirrel from a state where both children are content needs no comfort
    task = _task()
    found = plan(task, time_limit=10)
    seq = [h for h in happenings_of(task, found) if task.actions[h.action].name != "comfort"]
    seq = compress(task, seq)
    values = tuple(0.9 for _ in task.fluents)  # pleasure c1, c2
    assert check(task, seq, task.init_atoms, values) is None
    assert check(task, seq) is not None  # from the initial state c2 is below 0


def test_compress_moves_a_lone_step_to_now():
    domain = parse_domain("""(define (domain one) (:predicates (lit))
     (:action light :parameters () :precondition (not (lit)) :effect (lit)))""", "one.pddl")
    task = ground(domain, parse_problem("(define (problem p) (:domain one) (:init) (:goal (lit)))",
                                        "p.pddl", domain))
    light = task.action_index[("light", ())].index
    assert compress(task, [Happening("inst", light, 5.0, 0.0)]) == [Happening("inst", light, 0.0, 0.0)]
    assert compress(task, [Happening("inst", light, 5.0, 0.0)], now=1.5)[0].time == 1.5


def test_compress_keeps_a_fluent_reader_after_its_writer_across_tasks():
    """go reads battery + reserve, which charge's end writes: EPSILON after it. Compressing
    the lock task first must leave nothing of its resources behind (they are cached per task)."""
    from test_search import CHARGE

    idle = _task("""(define (domain idle) (:predicates (p) (q))
     (:action x :parameters () :precondition (p) :effect (q))
     (:action y :parameters () :precondition (q) :effect (not (p))))""",
                 "(define (problem i) (:domain idle) (:init (p)) (:goal (q)))")
    # y is action 1 there, as go is here: its (cached) resources must not be go's
    compress(idle, [Happening("inst", i, 0.0, 0.0) for i in (0, 1)])
    task = _task(CHARGE, "(define (problem p) (:domain charge)"
                         " (:init (= (battery) 0) (= (reserve) 10)) (:goal (gone)))")
    charge, go = task.action_index[("charge", ())].index, task.action_index[("go", ())].index
    seq = [Happening("start", charge, 0.0, 10.0), Happening("end", charge, 10.0, 10.0),
           Happening("inst", go, 20.0, 0.0)]
    out = compress(task, seq)
    assert [h.time for h in out] == pytest.approx([0.0, 10.0, 10.001]) and check(task, out) is None


def test_happenings_of_names_an_unknown_step_with_its_arguments(lock):
    _, _, task = lock
    with pytest.raises(ValueError, match=r"unknown ground action \(solo a b\)"):
        happenings_of(task, Plan([Step(0.0, "solo", ("a", "b"), 3.0)]))


def test_compress_keeps_epsilon_from_the_latest_recent_happening_it_interferes_with():
    from test_search import BELL, BELL_PROBLEM

    task = _task(BELL, BELL_PROBLEM)
    ring, listen = task.action_index[("ring", ())].index, task.action_index[("listen", ())].index
    # listen read (quiet) at 5.0 and at 4.998 (listed last): ring writes it, after both
    recent = [(5.0, listen, "start"), (4.998, listen, "start")]
    out = compress(task, [Happening("start", ring, 9.0, 3.0), Happening("end", ring, 12.0, 3.0)],
                   5.0, recent)
    assert [h.time for h in out] == pytest.approx([5.001, 8.001])
