"""Search: valid temporal plans, chosen durations, concurrency, invariants, mid-execution."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.ground import ground
from planner.pddl import load, parse_domain, parse_problem
from planner.plan import parse_ipc
from planner.search import Unsolvable, plan
from planner.search.schedule import Happening, check, happenings_of
from planner.state import Running, State

FEATURES = Path(__file__).parent / "pddl_features"
SQUIRREL = """
(define (domain mini_squirrel)
 (:requirements :typing :durative-actions :duration-inequalities :numeric-fluents :negative-preconditions)
 (:types robot child waypoint toy)
 (:constants c1 c2 - child)
 (:predicates (robot_at ?r - robot ?w - waypoint) (toy_at ?t - toy ?w - waypoint)
              (holding ?r - robot ?t - toy) (free ?r - robot) (stored ?t - toy) (box_at ?w - waypoint)
              (not_busy))
 (:functions (pleasure ?c - child))
 (:durative-action move
  :parameters (?r - robot ?from ?to - waypoint)
  :duration (= ?duration 10)
  :condition (and (at start (robot_at ?r ?from)) (at start (not_busy))
                  (at start (>= (pleasure c1) 0)) (at start (>= (pleasure c2) 0)))
  :effect (and (at start (not (robot_at ?r ?from))) (at end (robot_at ?r ?to))
               (at start (not (not_busy))) (at end (not_busy))
               (at end (decrease (pleasure c1) 0.1)) (at end (decrease (pleasure c2) 0.1))))
 (:durative-action pickup
  :parameters (?r - robot ?t - toy ?w - waypoint)
  :duration (= ?duration 5)
  :condition (and (over all (robot_at ?r ?w)) (at start (toy_at ?t ?w)) (at start (free ?r))
                  (at start (not_busy)) (at start (>= (pleasure c1) 0)) (at start (>= (pleasure c2) 0)))
  :effect (and (at start (not (toy_at ?t ?w))) (at start (not (free ?r))) (at end (holding ?r ?t))
               (at start (not (not_busy))) (at end (not_busy))
               (at end (decrease (pleasure c1) 0.1)) (at end (decrease (pleasure c2) 0.1))))
 (:durative-action tidy
  :parameters (?r - robot ?t - toy ?w - waypoint)
  :duration (= ?duration 5)
  :condition (and (over all (robot_at ?r ?w)) (at start (box_at ?w)) (at start (holding ?r ?t))
                  (at start (not_busy)) (at start (>= (pleasure c1) 0)) (at start (>= (pleasure c2) 0)))
  :effect (and (at start (not (holding ?r ?t))) (at end (free ?r)) (at end (stored ?t))
               (at start (not (not_busy))) (at end (not_busy))
               (at end (decrease (pleasure c1) 0.1)) (at end (decrease (pleasure c2) 0.1))))
 (:durative-action comfort
  :parameters (?c - child)
  :duration (<= ?duration 30)
  :condition (and (at start (not_busy)) (at start (< (pleasure ?c) 0.5)) (over all (< (pleasure ?c) 1)))
  :effect (and (at start (not (not_busy))) (at end (not_busy))
               (at end (increase (pleasure ?c) (* ?duration 0.01))))))
"""
PROBLEM = """
(define (problem mini1) (:domain mini_squirrel)
 (:objects kenny - robot home w1 boxw - waypoint t1 - toy)
 (:init (robot_at kenny home) (free kenny) (not_busy) (box_at boxw) (toy_at t1 w1)
        (= (pleasure c1) 0.25) (= (pleasure c2) -0.2))
 (:goal (stored t1)))
"""


def _task(domain=SQUIRREL, problem=PROBLEM):
    d = parse_domain(domain, "d.pddl")
    return ground(d, parse_problem(problem, "p.pddl", d))


def _valid(task, p, state=None):
    """Check the printed plan (not the search's memory) on the ground task."""
    q = parse_ipc(p.to_ipc())
    if state is None:
        return check(task, happenings_of(task, q))
    run = [(r.end, task.action_index[(r.name, r.args)].index, r.duration) for r in state.running]
    atoms = frozenset(task.atom_index[a] for a in state.atoms if a in task.atom_index)
    values = tuple(state.fluents[f] for f in task.fluents)
    return check(task, happenings_of(task, q, run), atoms, values, run)


def test_squirrel_chooses_comfort_duration_that_just_suffices():
    task = _task()
    p = plan(task, time_limit=10)
    assert _valid(task, p) is None
    comforts = [s for s in p.steps if s.name == "comfort"]
    assert comforts and comforts[0].args == ("c2",)
    # c2 starts at -0.2: 20 time units (0.01 each) make it exactly 0 (>= 0 holds)
    assert comforts[0].duration == pytest.approx(20.0)
    assert all(0 < s.duration <= 30 for s in comforts)
    moves = [s for s in p.steps if s.name != "comfort"]
    assert moves[0].time >= comforts[0].time + 20 + 0.001 - 1e-9  # not_busy: epsilon after the end


def test_mid_execution_state_with_running_action():
    task = _task()
    # 12 s into a comfort of c2 lasting 20 s; the robot already stands at w1
    state = State(12.0, frozenset({("robot_at", "kenny", "w1"), ("free", "kenny"), ("box_at", "boxw"),
                                   ("toy_at", "t1", "w1")}),
                  {("pleasure", "c1"): 0.25, ("pleasure", "c2"): -0.2},
                  (Running("comfort", ("c2",), 0.0, 20.0),))
    p = plan(task, state=state, time_limit=5)
    assert _valid(task, p, state) is None
    assert all(s.time >= 20.0 + 0.001 - 1e-9 for s in p.steps)  # not_busy comes back at 20
    assert p.steps[0].name == "pickup"  # no move: it plans from where the robot is


def test_state_execution_helpers_follow_the_semantics():
    task = _task()
    s = State.initial(task)
    s = s.start(task, "comfort", ("c2",), 20.0)
    assert ("not_busy",) not in s.atoms and s.running[0].end == 20.0
    s = s.advance(task, 25.0)
    assert s.time == 25.0 and not s.running and s.fluents[("pleasure", "c2")] == pytest.approx(0.0)
    assert ("not_busy",) in s.atoms


def test_unreachable_goal_is_unsolvable():
    with pytest.raises(Unsolvable):
        plan(_task(problem=PROBLEM.replace("(toy_at t1 w1)", "")), time_limit=5)


WATCH = """(define (domain watch) (:requirements :durative-actions)
 (:predicates (at ?w) (watched))
 (:durative-action look :parameters (?w) :duration (= ?duration 5)
  :condition (over all (at ?w)) :effect (at end (watched)))
 (:durative-action go :parameters (?from ?to) :duration (= ?duration 5)
  :condition (at start (at ?from)) :effect (and (at start (not (at ?from))) (at end (at ?to)))))"""
WATCH_PROBLEM = """(define (problem p) (:domain watch) (:objects w1 w2) (:init (at w1))
 (:goal (and (watched) (at w2))))"""


def test_invariant_forbids_overlap():
    # nothing but look's over-all (at w1) keeps go from starting at once: without the
    # invariant the two would overlap (makespan 5.001) and the validator rejects that plan
    from planner.validate import validate

    d = parse_domain(WATCH, "watch.pddl")
    pr = parse_problem(WATCH_PROBLEM, "p.pddl", d)
    p = plan(ground(d, pr), time_limit=10)
    look, go = sorted(p.steps, key=lambda s: s.name != "look")
    assert (look.name, look.args, go.name, go.args) == ("look", ("w1",), "go", ("w1", "w2"))
    assert go.time >= look.time + look.duration + 0.001 - 1e-9
    assert p.makespan == pytest.approx(10.001)
    assert validate(d, pr, p).valid


def test_check_rejects_broken_plans():
    task = _task()
    p = plan(task, time_limit=10)
    seq = happenings_of(task, parse_ipc(p.to_ipc()))
    assert check(task, seq) is None
    first_move = next(h for h in seq if task.actions[h.action].name == "move" and h.kind == "start")
    early = [Happening(h.kind, h.action, h.time - 0.0005 if h.action == first_move.action else h.time,
                       h.duration) for h in seq]
    assert check(task, early) is not None  # closer than epsilon to comfort's end, or before it
    assert check(task, seq[:-2]) is not None  # goal not reached / still running


def test_concurrency_on_satellite(pddl_bench_root):
    base = pddl_bench_root / "ipc-2002" / "satellite-time-simple-automatic"
    task = ground(*load(base / "domain.pddl", base / "instances" / "instance-3.pddl"))
    p = plan(task, time_limit=20)
    assert _valid(task, p) is None
    overlapping = [(a, b) for a in p.steps for b in p.steps
                   if a is not b and a.time <= b.time < a.time + a.duration]
    assert overlapping
    assert p.makespan < sum(s.duration for s in p.steps)


@pytest.mark.parametrize("folder", ["driverlog-time-automatic", "satellite-time-automatic",
                                    "zenotravel-time-automatic", "zenotravel-time-simple-automatic"])
def test_ipc_small_instances_give_valid_plans(pddl_bench_root, folder):
    base = pddl_bench_root / "ipc-2002" / folder
    for i in (1, 2):
        task = ground(*load(base / "domain.pddl", base / "instances" / f"instance-{i}.pddl"))
        p = plan(task, time_limit=20)
        assert _valid(task, p) is None, (folder, i)
        assert p.makespan > 0


LOCK = """(define (domain lock) (:requirements :durative-actions)
 (:predicates (done ?x) (free))
 (:durative-action solo :parameters (?x) :duration (= ?duration 3)
  :condition (and (at start (free)) (at start (not (done ?x))))
  :effect (and (at start (not (free))) (at end (free)) (at end (done ?x))))
 (:durative-action team :parameters (?x) :duration (= ?duration 4)
  :condition (at start (not (done ?x))) :effect (at end (done ?x))))"""
LOCK_PROBLEM = """(define (problem p) (:domain lock) (:objects a b) (:init (free))
 (:goal (and (done a) (done b))))"""


def _sequential_first_plan(monkeypatch, task):
    """Make the first search return a known-bad plan: solo a, then solo b (makespan 6.001)."""
    from planner.search import search as S

    def bad_first(self, root, deadline, max_plateau=3000, fallback=True, rng=None):
        node = root
        for x in ("a", "b"):
            node = self.apply(node, ("start", task.action_index[("solo", (x,))].index, 3.0))
            node = self.apply(node, ("end",))
        assert self.is_goal(node)
        return node
        yield  # a search generator, as ehc_steps (ehc drains it)

    monkeypatch.setattr(S.Searcher, "ehc_steps", bad_first)


def test_anytime_improves_a_known_bad_first_plan(monkeypatch):
    d = parse_domain(LOCK, "lock.pddl")
    task = ground(d, parse_problem(LOCK_PROBLEM, "p.pddl", d))
    _sequential_first_plan(monkeypatch, task)
    assert plan(task, 5).makespan == pytest.approx(6.001)  # the first plan, kept as it is
    seen = []
    best = plan(task, time_limit=5, anytime=True, on_plan=seen.append)
    # the lock serialises two solos; a solo beside a team (or two teams) ends at 4
    assert seen[0].makespan == pytest.approx(6.001) and len(seen) >= 2
    assert best.makespan == pytest.approx(4.0) and best is seen[-1]
    assert [p.makespan for p in seen] == sorted((p.makespan for p in seen), reverse=True)
    assert best.stats["first_plan_s"] <= best.stats["at_s"] <= best.stats["seconds"]
    assert best.stats["found_by"] in ("search", "postopt") and best.stats["rounds"] >= 1
    assert _valid(task, best) is None


def test_anytime_never_worse_than_first():
    task = _task()
    first = plan(task, 5)  # the contract's positional form
    best = plan(task, time_limit=2, anytime=True)
    assert _valid(task, best) is None
    assert best.makespan <= first.makespan + 1e-9


def test_numeric_start_conditions_are_enforced():
    # each switch costs one unit of battery and needs one at start: 1 unit lights one room only
    domain = """(define (domain lamp) (:requirements :durative-actions :numeric-fluents)
     (:predicates (lit ?r)) (:functions (battery))
     (:durative-action switch :parameters (?r) :duration (= ?duration 1)
      :condition (at start (>= (battery) 1))
      :effect (and (at start (decrease (battery) 1)) (at end (lit ?r)))))"""
    problem = """(define (problem p) (:domain lamp) (:objects a b)
     (:init (= (battery) {b})) (:goal (and (lit a) (lit b))))"""
    task = _task(domain, problem.format(b=2))
    assert _valid(task, plan(task, time_limit=5)) is None
    with pytest.raises(Unsolvable):
        plan(_task(domain, problem.format(b=1)), time_limit=5)


def test_unexpected_state_is_regrounded():
    # the toy turns up at home (say a child moved it): pickup at home was pruned when grounding
    task = _task()
    assert ("pickup", ("kenny", "t1", "home")) not in task.action_index
    state = State(5.0, frozenset({("robot_at", "kenny", "home"), ("free", "kenny"), ("box_at", "boxw"),
                                  ("toy_at", "t1", "home"), ("not_busy",)}),
                  {("pleasure", "c1"): 0.3, ("pleasure", "c2"): 0.3})
    p = plan(task, state=state, time_limit=5)
    assert p.steps[0].name == "pickup" and p.steps[0].args == ("kenny", "t1", "home")
    assert p.steps[0].time == pytest.approx(5.0)


def test_overdue_running_action_ends_now():
    # replanning at 25 s while a 20 s comfort started at 0 has not been closed yet
    task = _task()
    state = State(25.0, frozenset({("robot_at", "kenny", "w1"), ("free", "kenny"), ("box_at", "boxw"),
                                   ("toy_at", "t1", "w1")}),
                  {("pleasure", "c1"): 0.25, ("pleasure", "c2"): -0.2},
                  (Running("comfort", ("c2",), 0.0, 20.0),))
    p = plan(task, state=state, time_limit=5)
    assert p.steps and all(s.time >= 25.0 for s in p.steps)


BELL = """(define (domain bell) (:requirements :durative-actions :negative-preconditions)
 (:predicates (rung) (quiet) (heard))
 (:durative-action ring :parameters () :duration (= ?duration 3)
  :condition (at start (quiet)) :effect (and (at start (not (quiet))) (at end (rung))))
 (:durative-action listen :parameters () :duration (= ?duration 1)
  :condition (at start (not (quiet))) :effect (at end (heard))))"""
BELL_PROBLEM = "(define (problem p) (:domain bell) (:init (quiet)) (:goal (and (rung) (heard))))"


@pytest.mark.parametrize("anytime", [False, True])
def test_a_plan_keeps_epsilon_from_an_action_started_at_the_states_own_time(anytime):
    """Replanning at the instant ring started (it took (quiet) away): listen reads (quiet),
    so it may start EPSILON later, not with ring's start (the validator agrees)."""
    from planner.validate import validate

    task = _task(BELL, BELL_PROBLEM)
    state = State(5.0, frozenset(), {}, (Running("ring", (), 5.0, 3.0),))
    p = plan(task, state=state, time_limit=1.0 if anytime else 5.0, anytime=anytime)
    assert [(s.name, s.time) for s in p.steps] == [("listen", pytest.approx(5.001))]
    d = parse_domain(BELL, "bell.pddl")
    pr = parse_problem(BELL_PROBLEM, "p.pddl", d)
    whole = "5.000: (ring) [3.000]\n" + p.to_ipc()
    assert validate(d, pr, whole).valid
    assert not validate(d, pr, whole.replace("5.001: (listen)", "5.000: (listen)")).valid


CHARGE = """(define (domain charge) (:requirements :durative-actions :duration-inequalities :numeric-fluents)
 (:predicates (gone)) (:functions (battery) (reserve))
 (:durative-action charge :parameters () :duration (and (>= ?duration 1) (<= ?duration 50))
  :effect (at end (increase (battery) (* 2 ?duration))))
 (:action go :parameters () :precondition (>= (+ (battery) (reserve)) 30) :effect (gone))
 (:action save :parameters () :precondition (gone) :effect (increase (reserve) 1)))"""


@pytest.mark.parametrize("reserve, durations", [(10.0, [1.0, 10.0, 50.0]), (24.0, [1.0, 3.0, 50.0])])
def test_candidate_durations_reach_a_threshold_on_two_fluents_exactly(reserve, durations):
    # go needs battery + reserve >= 30 (both change): charging 2/s from 0 reaches it after
    # (30 - reserve) / 2 s; the bounds 1 and 50 are candidates too
    from planner.search.search import Searcher

    task = _task(CHARGE, "(define (problem p) (:domain charge)"
                         f" (:init (= (battery) 0) (= (reserve) {reserve})) (:goal (gone)))")
    charge = task.action_index[("charge", ())]
    assert Searcher(task).durations(charge, task.init_values) == durations


def test_a_condition_linear_in_one_fluent_gives_that_fluent_its_threshold():
    # go needs 3 * battery - 60 >= 0: battery 20 is the value worth reaching exactly,
    # so charging 2/s from 0 for 10 s is a candidate duration beside the bounds
    from planner.search.search import Searcher

    domain = CHARGE.replace("(>= (+ (battery) (reserve)) 30)", "(>= (- (* 3 (battery)) 60) 0)")
    task = _task(domain, "(define (problem p) (:domain charge)"
                         " (:init (= (battery) 0) (= (reserve) 0)) (:goal (gone)))")
    searcher = Searcher(task)
    battery = task.fluent_index[("battery",)]
    assert searcher.targets[battery] == {(20.0, False)}
    assert searcher.durations(task.action_index[("charge", ())], task.init_values) == [1.0, 10.0, 50.0]


def test_an_at_end_duration_bound_limits_the_candidate_durations_and_the_checker():
    # cook soup takes >= 8 (at start) and <= the patience read at its end (6; 9 after a joke)
    from planner.search.search import Searcher

    task = ground(*load(FEATURES / "durations-domain.pddl", FEATURES / "durations-1.pddl"))
    cook, joke = task.action_index[("cook", ("soup",))], task.action_index[("entertain", ())]
    searcher, values = Searcher(task), list(task.init_values)
    assert searcher.durations(cook, task.init_values) == []
    values[task.fluent_index[("patience",)]] = 9.0
    assert searcher.durations(cook, tuple(values)) == [8.0, 9.0]
    alone = [Happening("start", cook.index, 0.0, 8.0), Happening("end", cook.index, 8.0, 8.0)]
    assert check(task, alone) == "(cook soup) duration 8.0 breaks an at-end duration constraint"
    helped = alone + [Happening("start", joke.index, 0.0, 1.0), Happening("end", joke.index, 1.0, 1.0)]
    assert check(task, helped) is None


PLATEAU = """(define (domain plateau) (:requirements :strips :negative-preconditions)
 (:predicates (on ?s) (a) (b))
 (:action flip :parameters (?s) :precondition (not (on ?s)) :effect (on ?s))
 (:action flop :parameters (?s) :precondition (on ?s) :effect (not (on ?s)))
 (:action make-a :parameters () :precondition (not (a)) :effect (and (a) (not (b))))
 (:action make-b :parameters () :precondition (not (b)) :effect (and (b) (not (a)))))"""


def test_best_first_search_alternates_its_queues_and_boosts_the_preferred_one(monkeypatch):
    """The dual-queue policy (as in Fast Downward): pop the preferred-operator queue and the
    regular queue in turn, the preferred one alone for 1000 expansions after each new best h,
    the other when one is empty. (a) and (b) exclude each other, so the search exhausts
    3 x 2^9 states, most of them long after its last improvement (at the 9th expansion)."""
    import heapq
    import time

    from planner.search import search as S

    switches = [f"s{i}" for i in range(9)]
    ons = " ".join(f"(on {s})" for s in switches)
    task = _task(PLATEAU, f"(define (problem p) (:domain plateau) (:objects {' '.join(switches)})"
                          f" (:init) (:goal (and (a) (b) {ons})))")
    events, queues = [], []  # queues: [regular, preferred] as eager first pushes to them

    class Recorder:
        def heappush(self, q, item):
            if not any(q is x for x in queues):
                queues.append(q)
            heapq.heappush(q, item)

        def heappop(self, q):
            sizes = [len(x) for x in queues] + [0]
            events.append(("pop", int(q is queues[0]), sizes[0], sizes[1]))  # 1: regular
            return heapq.heappop(q)

    searcher = S.Searcher(task)
    evaluate = searcher.evaluate

    def recorded(node):
        h = evaluate(node)
        events.append(("eval", h[0]))
        return h

    searcher.evaluate = recorded
    monkeypatch.setattr(S, "heapq", Recorder())
    goal, exhausted = searcher.eager(S._root(task, None)[0], time.monotonic() + 600)
    assert goal is None and exhausted
    best, boost, turn, pops = None, 0, 0, []
    for kind, *x in events:
        if kind == "eval":
            if best is None or x[0] < best:
                best, boost = x[0], (0 if best is None else 1000)
            continue
        turn += 1
        use = 0 if x[2] and (boost > 0 or turn % 2 == 0) else 1
        if not (x[1], x[2])[1 - use]:
            use = 1 - use
        pops.append((x[0], use))
        boost = max(0, boost - 1)
    used = [u for u, _ in pops]
    assert len(pops) > 4000 and 1000 < sum(used) < len(pops) - 1000  # both queues well used
    assert used == [e for _, e in pops]


WARM = """(define (domain warm) (:requirements :durative-actions :negative-preconditions)
 (:predicates (on ?s) (a) (b))
 (:durative-action flip :parameters (?s) :duration (= ?duration 1)
  :condition (at start (not (on ?s))) :effect (at end (on ?s)))
 (:durative-action flop :parameters (?s) :duration (= ?duration 2)
  :condition (at start (on ?s)) :effect (at end (not (on ?s))))
 (:action make-a :parameters () :precondition (not (a)) :effect (and (a) (not (b))))
 (:action make-b :parameters () :precondition (not (b)) :effect (and (b) (not (a)))))"""


@pytest.mark.parametrize("goal, end_seen", [
    ("(and (a) (b))", (False, True, False)),  # a flip's end is no help: not preferred
    ("(and (a) (b) (on s0))", (True, True, True)),  # the relaxed plan needs the running flip
])
def test_the_preferred_queue_holds_the_children_of_preferred_operators(monkeypatch, goal, end_seen):
    """A child joins the preferred queue when it starts an action of its parent's preferred
    set, or ends a running action when the relaxed plan needs one (or has no preferred start).
    (a) and (b) exclude each other: the search exhausts the space."""
    import heapq
    import time

    from planner.search import search as S

    task = _task(WARM, "(define (problem p) (:domain warm) (:objects s0) (:init)"
                          f" (:goal {goal}))")
    events, queues = [], []

    class Recorder:
        def heappush(self, q, item):
            if not any(q is x for x in queues):
                queues.append(q)
            events.append(("push", int(q is queues[0])))  # 1: regular
            heapq.heappush(q, item)

        def heappop(self, q):
            return heapq.heappop(q)

    searcher = S.Searcher(task)
    evaluate, h_of = searcher.evaluate, {}

    def recorded(node):
        h = h_of[id(node)] = evaluate(node)
        events.append(("eval", node))
        return h

    searcher.evaluate = recorded
    monkeypatch.setattr(S, "heapq", Recorder())
    goal, exhausted = searcher.eager(S._root(task, None)[0], time.monotonic() + 600)
    assert goal is None and exhausted
    got, want, kinds = [], [], set()
    for k, (kind, x) in enumerate(events):
        if kind != "eval" or x.parent is None or k + 1 >= len(events) or events[k + 1][0] != "push":
            continue
        h, step = h_of[id(x.parent)], x.step
        got.append(k + 2 < len(events) and events[k + 2] == ("push", 0))
        if step[0] in ("end", "til"):
            want.append(bool(h[3] or not h[2]))
            kinds.add((want[-1], bool(h[2]), bool(h[3])))  # (preferred, preferred starts, needed)
        else:
            want.append(step[1] in set(h[2]))
    assert got == want and end_seen in kinds and sum(got) > 100


def test_an_over_all_condition_on_the_duration_is_judged_at_the_chosen_duration():
    from planner.validate import validate

    domain = """(define (domain trip) (:requirements :durative-actions :duration-inequalities :numeric-fluents)
     (:predicates (there)) (:functions (battery))
     (:durative-action drive :parameters () :duration (and (>= ?duration 2) (<= ?duration 10))
      :condition (over all (>= (battery) ?duration)) :effect (at end (there))))"""
    problem = "(define (problem p) (:domain trip) (:init (= (battery) 6)) (:goal (there)))"
    task = _task(domain, problem)
    p = plan(task, time_limit=5)
    assert [s.name for s in p.steps] == ["drive"] and 2.0 <= p.steps[0].duration <= 6.0
    d = parse_domain(domain, "trip.pddl")
    assert validate(d, parse_problem(problem, "p.pddl", d), p).valid


def test_a_regrounded_task_keeps_a_numeric_goal_in_its_own_numbering():
    from planner.search.search import regrounded

    task = _task(problem=PROBLEM.replace("(:goal (stored t1))",
                                         "(:goal (and (stored t1) (>= (pleasure c1) 0)))"))
    state = State(5.0, frozenset({("robot_at", "kenny", "home"), ("free", "kenny"), ("box_at", "boxw"),
                                  ("toy_at", "t1", "home"), ("not_busy",)}),
                  {("pleasure", "c1"): 0.3, ("pleasure", "c2"): 0.3})
    new = regrounded(task, state)  # the toy at home: pickup at home was pruned, so it regrounds
    assert new is not task
    c1 = new.fluent_index[("pleasure", "c1")]
    assert new.goal.num == ((">=", ("f", c1)),)
    stored = frozenset({new.atom_index[("stored", "t1")]})
    values = list(new.init_values)
    values[c1] = 0.1
    assert new.goal.test(stored, tuple(values))
    values[c1] = -0.1
    assert not new.goal.test(stored, tuple(values))
WINDOW = """(define (domain window) (:requirements :durative-actions)
 (:predicates (open) (done))
 (:durative-action hold :parameters () :duration (= ?duration 5)
  :condition (at start (not (open))) :effect (and (at start (open)) (at end (not (open)))))
 (:durative-action pass :parameters () :duration (= ?duration 1)
  :condition (over all (open)) :effect (at end (done))))"""
WINDOW_PROBLEM = "(define (problem p) (:domain window) (:init) (:goal (done)))"


def test_which_tasks_are_searched_one_action_at_a_time_first():
    from planner.search.search import sequential_first

    lock = _task(LOCK, LOCK_PROBLEM)
    assert sequential_first(lock)  # fixed durations, a lock taken at start and given back at end
    assert not sequential_first(_task())  # comfort's duration is free
    # hold's start gives what its end takes back: pass must run inside it
    assert not sequential_first(_task(WINDOW, WINDOW_PROBLEM))


def test_free_durations_alone_make_the_sequential_climb_go_first(monkeypatch):
    """comfort's free duration is all that keeps _task() from being temporally simple: its
    first plan comes from the sequential EHC alone; when that climb gives up on a plateau,
    the temporal EHC and the sequential lazy GBFS (interleaved) still find one. A task that
    needs concurrency (WINDOW) or is simple (LOCK) is not of this kind."""
    from planner.search import search as S

    task = _task()
    assert S.sequential_climb_first(task) and S.sequential_first(task, free=True)
    assert not S.sequential_climb_first(_task(LOCK, LOCK_PROBLEM))
    assert not S.sequential_climb_first(_task(WINDOW, WINDOW_PROBLEM))
    p = plan(task, time_limit=10)
    assert p.stats["first_search"] == "sequential" and _valid(task, p) is None
    calls = []
    real = S.Searcher.ehc_steps

    def climb_gives_up(self, root, deadline, max_plateau=3000, fallback=True, rng=None):
        calls.append((self.sequential, fallback))
        if self.sequential:
            return None
        return (yield from real(self, root, deadline, max_plateau, fallback, rng))

    monkeypatch.setattr(S.Searcher, "ehc_steps", climb_gives_up)
    q = plan(task, time_limit=10)
    assert calls[:2] == [(True, False), (False, True)]  # the climb alone, then the portfolio
    assert _valid(task, q) is None


def test_sequential_search_runs_one_action_at_a_time_and_the_plan_is_compressed():
    from planner.search.search import Searcher, _finish_seq, _root, lazy_gbfs

    task = _task(LOCK, LOCK_PROBLEM)
    one = Searcher(task, sequential=True)
    root, fixed = _root(task, None)
    ops = list(one.successors(root))
    assert {op[0] for op in ops} == {"seq"}
    assert all(one.apply(root, op).running == () for op in ops)  # started and ended at once
    for search in (lambda: one.ehc(root, 1e18), lambda: lazy_gbfs(one, root, 1e18)[0]):
        goal = search()
        assert goal is not None and one.is_goal(goal)
        node = goal
        while node.parent is not None:  # nothing ever runs beside the last start
            assert len(node.running) <= 1
            node = node.parent
        seq, makespan = _finish_seq(task, root, fixed, goal)
        assert check(task, seq) is None
        assert makespan <= goal.time  # compressed: the independent team actions overlap
    # the pass action only fits inside hold: a sequential search finds nothing, exhaustively
    window = _task(WINDOW, WINDOW_PROBLEM)
    root, _ = _root(window, None)
    assert lazy_gbfs(Searcher(window, sequential=True), root, 1e18) == (None, True)


def test_sequential_search_takes_over_when_the_temporal_one_fails(monkeypatch):
    from planner.search import search as S

    task = _task(LOCK, LOCK_PROBLEM)
    real = S.Searcher.ehc_steps

    def temporal_fails(self, root, deadline, *args, **kw):
        if not self.sequential:
            return None
        return (yield from real(self, root, deadline, *args, **kw))

    monkeypatch.setattr(S.Searcher, "ehc_steps", temporal_fails)
    p = plan(task, time_limit=5)
    assert p.stats["first_search"] == "sequential"
    assert _valid(task, p) is None
    # a task that needs concurrency still gets its plan from the temporal search
    window = _task(WINDOW, WINDOW_PROBLEM)
    q = plan(window, time_limit=5)
    assert q.stats["first_search"] == "temporal" and _valid(window, q) is None


def test_randomised_restarts_find_other_valid_plans(pddl_bench_root):
    from planner.search import search as S

    base = pddl_bench_root / "ipc-2002" / "driverlog-time-simple-automatic"
    task = ground(*load(base / "domain.pddl", base / "instances" / "instance-3.pddl"))
    root, fixed = S._root(task, None)
    one = S.Searcher(task, sequential=True)
    plain = S._finish_seq(task, root, fixed, one.ehc(root, 1e18, fallback=False))[0]
    rng, found = __import__("random").Random(1), set()
    for _ in range(4):
        seq, _ = S._finish_seq(task, root, fixed, one.ehc(root, 1e18, fallback=False, rng=rng))
        assert check(task, seq) is None
        found.add(tuple((h.kind, h.action) for h in seq))
    assert len(found) > 1 or found != {tuple((h.kind, h.action) for h in plain)}
    # nothing better ever comes: the restarts stop after RESTARTS in a row, each plan offered
    offered = []
    n = S._restarts(task, S.Searcher(task), root, fixed, __import__("time").monotonic() + 60, lambda: True,
                    lambda m, seq, how: offered.append((m, how)), lambda seq: None, lambda: 0.0)
    assert n == S.RESTARTS and len(offered) == n and {h for _, h in offered} == {"restart"}


def test_searches_stop_at_the_deadline_inside_a_wide_expansion(monkeypatch, pddl_bench_root):
    from planner.search import search as S

    base = pddl_bench_root / "ipc-2002" / "satellite-time-simple-automatic"
    task = ground(*load(base / "domain.pddl", base / "instances" / "instance-3.pddl"))
    root, _ = S._root(task, None)
    clock = iter(range(10**6))  # every reading of the clock is one second later
    monkeypatch.setattr(S._time, "monotonic", lambda: float(next(clock)))
    for sequential in (False, True):
        one = S.Searcher(task, sequential=sequential)
        assert len(list(one.successors(root))) > 10
        h0 = one.evaluate(root)
        start = S._time.monotonic()
        no_better = (float("-inf"),) + h0[1:]  # no child ever beats it: the climb tries them all
        assert S.drain(one._climb(root, no_better, start + 3, False, 10**6)) is None
        assert one.evaluated <= 4  # not every child of the root
        one.evaluated = 0
        assert one.eager(root, S._time.monotonic() + 3) == (None, False)
        assert one.evaluated <= 4


def test_a_running_action_the_domain_lacks_is_named_in_the_error():
    from planner.search.search import regrounded

    task = _task()
    state = State(5.0, frozenset({("robot_at", "kenny", "home"), ("free", "kenny"), ("box_at", "boxw"),
                                  ("not_busy",)}),
                  {("pleasure", "c1"): 0.3, ("pleasure", "c2"): 0.3},
                  (Running("dance", ("kenny",), 4.0, 3.0),))
    with pytest.raises(ValueError, match=r"^running action \(dance kenny\) is not in the domain$"):
        regrounded(task, state)


def test_a_goal_formula_is_renumbered_part_by_part():
    from types import SimpleNamespace

    from planner.search.search import _remap_formula

    old = SimpleNamespace(atoms=[("p",), ("q",), ("r",)])
    new = SimpleNamespace(atom_index={("q",): 0, ("p",): 1})  # r is gone
    f = ("or", ("a", 0), ("and", ("na", 1), ("a", 2)), ("n", (">=", ("f", 0))), ("na", 2))
    assert _remap_formula(f, old, new, {0: 3}) == (
        "or", ("a", 1), ("and", ("na", 0), ("F",)), ("n", (">=", ("f", 3))), ("T",))
    assert _remap_formula(None, old, new, {}) is None


@pytest.mark.parametrize("polish, checks, kicks", [(None, 1, 0), (True, 1, 0), (False, 0, None)])
def test_polishing_follows_anytime_unless_told(polish, checks, kicks):
    # patience 0: no bounded restart and no kick runs, but the first plan is polished (one
    # check of it) and the kicks are counted exactly when polishing is on
    task = _task(LOCK, LOCK_PROBLEM)
    p = plan(task, time_limit=5, anytime=True, patience=0.0, polish=polish)
    assert p.stats["postopt_checks"] == checks
    assert p.stats.get("kicks") == kicks
    assert not p.stats["optimal_in_search_space"]
    assert _valid(task, p) is None


def test_bounded_restarts_alone_improve_a_known_bad_first_plan_and_prove_the_bound(monkeypatch):
    # no polishing: each greedy restart must end before the last plan (EPSILON earlier);
    # after 4.0 (a solo beside a team) no plan ends earlier, and the search space says so
    d = parse_domain(LOCK, "lock.pddl")
    task = ground(d, parse_problem(LOCK_PROBLEM, "p.pddl", d))
    _sequential_first_plan(monkeypatch, task)
    seen = []
    best = plan(task, time_limit=30, anytime=True, polish=False, patience=10.0, on_plan=seen.append)
    assert [round(p.makespan, 6) for p in seen] == [6.001, 4.0]
    assert best.stats["optimal_in_search_space"] and best.stats["rounds"] == 2
    assert {p.stats["found_by"] for p in seen} == {"search"}
    assert best.stats["postopt_checks"] == 0
    assert _valid(task, best) is None


def test_a_plan_shorter_by_no_more_than_the_tolerance_does_not_replace_the_best():
    # the incumbent ends at 4.000000001; the search's first plan at 4.0, exactly TOLERANCE
    # (1e-9) earlier: no improvement, so the incumbent stays and on_plan hears of it alone
    task = _task(LOCK, LOCK_PROBLEM)
    incumbent = parse_ipc("0.000: (solo a) [3.000]\n0.000: (team b) [4.000000001]\n")
    seen = []
    p = plan(task, 5, incumbent=incumbent, on_plan=seen.append)
    assert p.stats["found_by"] == "incumbent" and p.stats["first_search"] == "temporal"
    assert len(seen) == 1 and seen[0] is p
    assert [s.duration for s in p.steps] == [3.0, 4.000000001]


SWITCHES = """(define (domain switches) (:requirements :strips :negative-preconditions)
 (:predicates (on ?s))
 (:action flip :parameters (?s) :precondition (not (on ?s)) :effect (on ?s)))"""


def test_the_climb_expands_a_plateau_layer_in_the_order_of_h_ff():
    # h is stubbed: the first layer is a plateau (s0: h_ff 5 but a long relaxed time, s1 and
    # s2 worse by h_ff, sooner by time); the second layer's first better child comes from the
    # node with the least h_ff, s0, not from s1 (the least time)
    import time

    from planner.search import search as S

    task = _task(SWITCHES, "(define (problem p) (:domain switches) (:objects s0 s1 s2) (:init)"
                           " (:goal (and (on s0) (on s1) (on s2))))")
    on = {task.atom_index[("on", s)]: s for s in ("s0", "s1", "s2")}
    layer1 = {"s0": (5, 9.0), "s1": (6, 1.0), "s2": (7, 5.0)}

    def stub(node):
        names = sorted(on[p] for p in node.atoms)
        if not names:
            h = (5, 3.0)
        elif len(names) == 1:
            h = layer1[names[0]]
        else:
            h = (4, 0.0) if "s2" in names else (5, 0.0)
        return (*h, (), False, [])

    searcher = S.Searcher(task)
    searcher.evaluate = stub
    root = S._root(task, None)[0]
    child, h = S.drain(searcher._climb(root, stub(root), time.monotonic() + 600, False, 1000))
    assert sorted(on[p] for p in child.atoms) == ["s0", "s2"] and h[0] == 4


def test_every_polish_of_an_anytime_plan_keeps_to_the_patience_given(monkeypatch):
    # the first plan's polish and each kicked neighbour's: all stop after `patience` seconds
    # without a gain (here the search space is not exhausted, so the kicks run)
    from planner.search.postopt import Polisher

    calls = []
    improve, kick = Polisher.improve, Polisher.kick

    def spy_improve(self, seq, deadline, on_better=None, patience=None):
        calls.append(("improve", patience))
        return improve(self, seq, deadline, on_better, patience)

    def spy_kick(self, seq, rng):
        got = kick(self, seq, rng)
        calls.append(("kick", got is not None))
        return got

    monkeypatch.setattr(Polisher, "improve", spy_improve)
    monkeypatch.setattr(Polisher, "kick", spy_kick)
    task = _task()
    p = plan(task, time_limit=10, anytime=True, patience=1.5)
    assert not p.stats["optimal_in_search_space"] and p.stats["kicks"] >= 1
    assert ("kick", True) in calls
    assert {x for kind, x in calls if kind == "improve"} == {1.5}
    assert _valid(task, p) is None


def test_the_climb_tries_a_numeric_repair_the_relaxed_plan_leaves_out(monkeypatch):
    """When no helpful child (the relaxed plan's starts) is better and the climb has seen
    REPAIR_AFTER nodes (here 0), EHC's helpful climb tries the numeric repairs among the
    children (comfort: it changes a fluent and leaves the atoms as it found them; so does a
    move that goes nowhere) before it goes deeper; a child that is neither helpful nor a
    repair is not tried."""
    import time

    from planner.search import search as S

    monkeypatch.setattr(S, "REPAIR_AFTER", 0)

    task = _task(problem=PROBLEM.replace("(= (pleasure c2) -0.2)", "(= (pleasure c2) 0.3)"))
    searcher = S.Searcher(task)
    # comfort c1, comfort c2, and the moves that go nowhere (they only lower pleasure)
    assert sorted(f"{task.actions[i].name} {task.actions[i].args[-1]}" for i in searcher.repairs) == \
        ["comfort c1", "comfort c2", "move boxw", "move home", "move w1"]
    go = (task.action_index[("move", ("kenny", "home", "w1"))].index,)
    tried = []

    def evaluate(node):  # only a comfort lowers h; the relaxed plan names one move only
        a = task.actions[node.step[1]]
        tried.append(" ".join((a.name, *a.args[1:])))
        return (4.0 if a.name == "comfort" else 5.0), 0.0, go, False, list(go)

    searcher.evaluate = evaluate
    root = S._root(task, None)[0]
    step = S.drain(searcher._climb(root, (5.0, 0.0, go, False, list(go)), time.monotonic() + 60, True, 1000))
    assert step is not None and step[1][0] == 4.0
    assert task.actions[step[0].step[1]].name == "comfort" and step[0].parent is root
    # the helpful move, the repairs in order (move home->boxw is neither: never tried)
    assert tried == ["move home w1", "move home home", "comfort"]


def test_the_portfolio_interleaves_strategies_by_evaluations():
    """A strategy stuck on a plateau (it never returns) costs the others a fixed share of the
    turns, not the whole search: the second one's goal is found, after the first strategy's
    share of evaluations per turn (not before, not all of them); one that gives up (None)
    leaves its turns to the others; a strategy that finds nothing in time gives (None, None)."""
    from planner.search import search as S

    log = []

    def stuck():
        while True:
            log.append("stuck")
            yield

    def finds(n, goal):
        for _ in range(n):
            log.append("finds")
            yield
        return goal

    def gives_up():
        log.append("gives up")
        return None
        yield

    won = S.portfolio([stuck(), gives_up(), finds(3 * S.SLICE, "goal")], S._time.monotonic() + 60, [2, 1, 1])
    assert won == (2, "goal")
    # turns: stuck 2 slices, gives up (once), finds 1 slice; stuck and finds twice more; the
    # goal comes with finds' next() after its last yield, in a fourth turn
    assert log.count("gives up") == 1 and log.count("finds") == 3 * S.SLICE
    assert log.count("stuck") == 3 * 2 * S.SLICE + 2 * S.SLICE
    assert log[:2 * S.SLICE] == ["stuck"] * (2 * S.SLICE)
    assert S.portfolio([stuck(), gives_up()], S._time.monotonic() - 1) == (None, None)
    assert S.portfolio([gives_up(), gives_up()], S._time.monotonic() + 600) == (None, None)


GROW = """(define (domain grow) (:requirements :durative-actions :fluents)
 (:predicates (ready) (done)) (:functions (len))
 (:durative-action stretch :parameters () :duration (= ?duration 2)
  :condition (at start (not (ready))) :effect (and (at end (ready)) (at end (increase (len) 3))))
 (:durative-action work :parameters () :duration (= ?duration (len))
  :condition (at start (ready)) :effect (at end (done))))"""
GROW_PROBLEM = "(define (problem p) (:domain grow) (:init (= (len) 1)) (:goal (done)))"


def test_a_duration_a_fluent_sets_is_read_from_the_state_each_time():
    """Constant durations are computed once per action; one that reads a fluent (work's
    (len), which stretch lengthens) is not: 1 at the start, 4 after stretch, and the
    plan's work lasts 4."""
    from planner.search.search import Searcher

    task = _task(GROW, GROW_PROBLEM)
    s = Searcher(task)
    stretch, work = (task.action_index[(n, ())] for n in ("stretch", "work"))
    f = task.fluent_index[("len",)]
    for _ in range(2):
        assert s.durations(stretch, task.init_values) == [2.0]
    assert s.durations(work, task.init_values) == [1.0]
    values = list(task.init_values)
    values[f] = 4.0
    assert s.durations(work, tuple(values)) == [4.0]
    p = plan(task, time_limit=5)
    assert [(st.name, st.duration) for st in p.steps] == [("stretch", 2.0), ("work", 4.0)]
    assert _valid(task, p) is None
