"""The relaxed-plan heuristic, checked against values worked out by hand on tiny tasks."""

from __future__ import annotations

import math

import pytest
from test_search import LOCK, LOCK_PROBLEM, WATCH, WATCH_PROBLEM, _task

from planner.ground import ground
from planner.pddl import parse_domain, parse_problem
from planner.search.heuristic import INF, RelaxedPlanHeuristic, interval, linear_in, satisfiable


def _ground(domain, problem):
    d = parse_domain(domain, "d.pddl")
    return ground(d, parse_problem(problem, "p.pddl", d))


def _names(task, ids):
    return [f"{task.actions[i].name} {' '.join(task.actions[i].args)}" for i in ids]


def test_interval_arithmetic_bounds_each_operator():
    lo, hi = [2.0, -1.0], [3.0, 4.0]
    f0, f1 = ("f", 0), ("f", 1)
    assert interval(("c", 7.0), lo, hi, 0, 0) == (7.0, 7.0)
    assert interval(f1, lo, hi, 0, 0) == (-1.0, 4.0)
    assert interval(("d",), lo, hi, 0.5, 9.0) == (0.5, 9.0)
    assert interval(("neg", f0), lo, hi, 0, 0) == (-3.0, -2.0)
    assert interval(("+", f0, f1), lo, hi, 0, 0) == (1.0, 7.0)
    assert interval(("-", f0, f1), lo, hi, 0, 0) == (-2.0, 4.0)
    assert interval(("*", f0, f1), lo, hi, 0, 0) == (-3.0, 12.0)
    assert interval(("/", f1, f0), lo, hi, 0, 0) == (-0.5, 2.0)
    # a divisor interval holding 0 leaves the quotient unbounded
    assert interval(("/", f0, f1), lo, hi, 0, 0) == (-INF, INF)
    # 0 * inf counts as 0 (an unreached fluent times a zero coefficient)
    assert interval(("*", ("c", 0.0), f0), [0.0], [INF], 0, 0) == (0.0, 0.0)


@pytest.mark.parametrize("op, lo, hi, expected", [
    (">=", -2.0, 0.0, True), (">=", -2.0, -0.1, False),
    (">", -2.0, 0.0, False), (">", -2.0, 0.1, True),
    ("<=", 0.0, 2.0, True), ("<=", 0.1, 2.0, False),
    ("<", 0.0, 2.0, False), ("<", -0.1, 2.0, True),
    ("=", -1.0, 1.0, True), ("=", 0.5, 1.0, False), ("=", -1.0, -0.5, False),
])
def test_a_condition_is_satisfiable_when_its_interval_can_meet_it(op, lo, hi, expected):
    # the condition is (op (f0) 0): satisfiable when some value in [lo, hi] meets it
    assert satisfiable((op, ("f", 0)), [lo], [hi], 0, 0) is expected


def test_an_undefined_fluent_satisfies_nothing():
    assert not satisfiable((">=", ("f", 0)), [math.nan], [math.nan], 0, 0)


def test_linear_in_gives_offset_and_slope():
    # 3 + 2 * f0 + f1 around f0 = 5, f1 = 1: alpha = 3 + 1 = 4, beta = 2
    e = ("+", ("+", ("c", 3.0), ("*", ("c", 2.0), ("f", 0))), ("f", 1))
    assert linear_in(e, 0, [5.0, 1.0]) == pytest.approx((4.0, 2.0))


def test_two_independent_goals_cost_two_actions_in_parallel_time():
    task = _ground(LOCK, LOCK_PROBLEM)
    h_ff, h_time, preferred, running_needed, relaxed = RelaxedPlanHeuristic(task)(
        task.init_atoms, task.init_values, [])
    # the relaxation ignores that solo takes the lock: both solos, side by side, end at 3
    assert (h_ff, h_time, running_needed) == (2.0, 3.0, False)
    assert _names(task, relaxed) == ["solo a", "solo b"]
    assert sorted(_names(task, preferred)) == ["solo a", "solo b"]


def test_running_actions_supply_their_end_effects_at_their_end():
    task = _ground(LOCK, LOCK_PROBLEM)
    solo_a = task.action_index[("solo", ("a",))].index
    # solo a runs until 3 and holds the lock: done b comes from team b at 4 (solo b: 3 + 3)
    h_ff, h_time, preferred, running_needed, relaxed = RelaxedPlanHeuristic(task)(
        frozenset(), task.init_values, [(3.0, solo_a, 3.0)], 0.0)
    assert (h_ff, h_time, running_needed) == (1.0, 4.0, True)
    assert _names(task, relaxed) == ["team b"] and _names(task, preferred) == ["team b"]


def test_goal_state_costs_nothing_and_dead_ends_cost_infinity():
    task = _ground(LOCK, LOCK_PROBLEM)
    done = frozenset({task.atom_index[("done", "a")], task.atom_index[("done", "b")]})
    assert RelaxedPlanHeuristic(task)(done, task.init_values, []) == (0.0, 0.0, (), False, [])
    no_team = LOCK[:LOCK.index(" (:durative-action team")] + ")"
    locked = _ground(no_team, LOCK_PROBLEM.replace("(:init (free))", "(:init)"))
    assert RelaxedPlanHeuristic(locked)(locked.init_atoms, locked.init_values, [])[:2] == (INF, INF)


ASSIGN = """(define (domain dial) (:requirements :numeric-fluents)
 (:predicates (open)) (:functions (dial))
 (:action set :parameters () :precondition (not (open)) :effect (assign (dial) 5))
 (:action unlock :parameters () :precondition (>= (dial) THRESHOLD) :effect (open)))"""


@pytest.mark.parametrize("threshold, reachable", [(5, True), (10, False)])
def test_an_assign_reaches_its_value_and_no_further(threshold, reachable):
    # set puts the dial at 5, however often it runs: a lock at 10 is a dead end
    task = _ground(ASSIGN.replace("THRESHOLD", str(threshold)),
                   "(define (problem p) (:domain dial) (:init (= (dial) 0)) (:goal (open)))")
    h = RelaxedPlanHeuristic(task)(task.init_atoms, task.init_values, [])
    assert (h[0] < INF) == reachable
    if reachable:
        assert h[0] == 2.0  # set, then unlock


def test_a_decrease_never_lifts_a_fluent():
    # drain takes 3 from a tank of 5 as often as it likes: the tank never reaches 10
    dom = ASSIGN.replace("(assign (dial) 5)", "(decrease (dial) 3)").replace("THRESHOLD", "10")
    task = _ground(dom, "(define (problem p) (:domain dial) (:init (= (dial) 5)) (:goal (open)))")
    assert RelaxedPlanHeuristic(task)(task.init_atoms, task.init_values, [])[0] == INF


def test_over_all_conditions_and_end_effects_chain_in_time():
    task = _ground(WATCH, WATCH_PROBLEM)
    h_ff, h_time, preferred, _, relaxed = RelaxedPlanHeuristic(task)(
        task.init_atoms, task.init_values, [])
    assert (h_ff, h_time) == (2.0, 5.0)
    assert _names(task, relaxed) == ["look w1", "go w1 w2"]


def test_numeric_threat_and_comfort_in_the_mini_squirrel():
    # c2 starts at -0.2: comfort c2 first (20 s at 0.01/s to reach 0), then the task.
    # Each task action lowers c1's pleasure (0.25) by 0.1: it survives two such harms, so
    # the threat to c1's >= 0 costs 1 / (2 + 1). h_time is pinned as computed (regression).
    task = _task()
    h_ff, h_time, preferred, running_needed, relaxed = RelaxedPlanHeuristic(task)(
        task.init_atoms, task.init_values, [])
    assert _names(task, preferred) == ["comfort c2"]
    assert _names(task, relaxed) == ["comfort c2", "move kenny home w1", "move kenny home boxw",
                                     "pickup kenny t1 w1", "tidy kenny t1 boxw"]
    assert h_ff == pytest.approx(5 + 1 / 3) and h_time == pytest.approx(20.001)
    assert not running_needed


FILL = """(define (domain fill) (:requirements :fluents :durative-actions)
 (:predicates (done)) (:functions (level) (cap))
 (:durative-action fill :parameters () :duration (= ?duration 2)
  :condition (at start (< (level) (cap))) :effect (at end (increase (level) 1)))
 (:action finish :parameters () :precondition (>= (level) {n}) :effect (done)))"""


@pytest.mark.parametrize("n, h_ff, h_time", [(1, 2.0, 2.0), (3, 4.0, 6.0), (5, 6.0, 10.0),
                                             (39, 40.0, 78.0), (41, INF, INF)])
def test_numeric_effects_repeat_until_a_condition_is_reached_up_to_the_cap(n, h_ff, h_time):
    # n fills of +1 (2 s each, one after the other in relaxed time) then finish; more than
    # MAX_REPEATS (40) repeats counts as a dead end
    task = _ground(FILL.format(n=n), """(define (problem p) (:domain fill)
      (:init (= (level) 0) (= (cap) 1000)) (:goal (done)))""")
    got = RelaxedPlanHeuristic(task)(task.init_atoms, task.init_values, [])
    assert got[:2] == (h_ff, h_time)
    assert _names(task, got[4]) == (["fill ", "finish "] if h_ff < INF else [])


SHARE = """(define (domain share) (:requirements :fluents)
 (:predicates (a-done) (b-done)) (:functions (calm))
 (:action a :parameters () :precondition (>= (calm) 0) :effect (and (a-done) (decrease (calm) 1)))
 (:action b :parameters () :precondition (>= (calm) 0) :effect (b-done)))"""


@pytest.mark.parametrize("goal, h_ff, relaxed", [("(and (a-done) (b-done))", 3.0, ["a ", "b "]),
                                                ("(a-done)", 1.0, ["a "])])
def test_a_harm_counts_when_another_relaxed_action_needs_the_condition(goal, h_ff, relaxed):
    # a takes calm from 0.5 to -0.5. With b in the relaxed plan, b's (>= (calm) 0) may come
    # after a: one more action to restore it (1 / (0 harms survived + 1)). With a alone, a's
    # own precondition is judged before its effect: no threat.
    task = _ground(SHARE, f"(define (problem p) (:domain share) (:init (= (calm) 0.5)) (:goal {goal}))")
    got = RelaxedPlanHeuristic(task)(task.init_atoms, task.init_values, [])
    assert got[0] == h_ff and _names(task, got[4]) == relaxed


DRIVE = """(define (domain drive) (:requirements :fluents :durative-actions :duration-inequalities)
 (:predicates (there)) (:functions (battery))
 (:durative-action drive :parameters () :duration (<= ?duration 10)
  :condition (at start (>= (battery) (* 2 ?duration)))
  :effect (and (at end (there)) (at end (decrease (battery) (* 2 ?duration))))))"""


@pytest.mark.parametrize("battery, h", [(6.0, (1.0, 0.001)), (0.0, (INF, INF))])
def test_a_condition_on_the_duration_is_relaxed_over_every_duration_from_the_shortest(battery, h):
    # (>= (battery) (* 2 ?duration)) for some duration in [0.001, inf): battery >= 0.002
    task = _ground(DRIVE, f"(define (problem p) (:domain drive) (:init (= (battery) {battery}))"
                          " (:goal (there)))")
    assert RelaxedPlanHeuristic(task)(task.init_atoms, task.init_values, [])[:2] == h


HALVE = """(define (domain halve) (:requirements :fluents :durative-actions)
 (:predicates (done)) (:functions (level))
 (:durative-action halve :parameters () :duration (= ?duration 2)
  :condition (at start (>= (level) 0)) :effect (at end (scale-down (level) 2)))
 (:action finish :parameters () :precondition (<= (level) 3) :effect (done)))"""


def test_a_running_scale_down_leaves_its_value_behind_for_the_relaxation():
    # level 4: halve (2 s) then finish; with halve already running, 4 / 2 = 2 <= 3 at its end
    task = _ground(HALVE, "(define (problem p) (:domain halve) (:init (= (level) 4)) (:goal (done)))")
    h = RelaxedPlanHeuristic(task)
    halve = task.action_index[("halve", ())].index
    assert h(task.init_atoms, task.init_values, [])[:2] == (2.0, 2.0)
    got = h(task.init_atoms, task.init_values, [(2.0, halve, 2.0)], 0.0)
    assert got[:2] == (1.0, 2.0) and _names(task, got[4]) == ["finish "]


PUMP = """(define (domain pump) (:requirements :fluents :conditional-effects)
 (:predicates (done) (noisy)) (:functions (level) (noise))
 (:action hush :parameters () :precondition (noisy) :effect (not (noisy)))
 (:action pump :parameters () :precondition (not (done))
  :effect (and (increase (level) 1) (when (noisy) (increase (noise) 1))))
 (:action finish :parameters () :precondition (>= (level) 2) :effect (done)))"""


def test_a_conditional_numeric_effect_adds_to_the_plain_ones():
    # pump raises the level by 1 whatever happens, and the noise too while noisy: two
    # pumps reach level 2, then finish (3 actions); the conditional part hides nothing
    task = _ground(PUMP, "(define (problem p) (:domain pump)"
                         " (:init (noisy) (= (level) 0) (= (noise) 0)) (:goal (done)))")
    pump = task.action_index[("pump", ())]
    assert pump.start.effect.num and pump.start.effect.conditional  # both kinds, as written
    got = RelaxedPlanHeuristic(task)(task.init_atoms, task.init_values, [])
    assert got[0] == 3.0 and _names(task, got[4]) == ["pump ", "finish "]


SHARE2 = """(define (domain share) (:requirements :fluents)
 (:predicates (a-done) (b-done)) (:functions (calm) (need))
 (:action a :parameters () :precondition (>= (- (calm) (need)) 0)
  :effect (and (a-done) (decrease (calm) 1)))
 (:action b :parameters () :precondition (>= (- (calm) (need)) 0) :effect (b-done))
 (:action raise :parameters () :precondition (b-done) :effect (increase (need) 1)))"""


def test_threats_are_counted_on_conditions_of_one_fluent_only():
    # as SHARE, but the condition reads two fluents (calm - need >= 0): not linear in one
    # fluent, so a's harm to it is left to the search; h is the two actions alone
    task = _ground(SHARE2, "(define (problem p) (:domain share) (:init (= (calm) 0.5) (= (need) -0.5))"
                           " (:goal (and (a-done) (b-done))))")
    h = RelaxedPlanHeuristic(task)
    assert h.lin == {}
    got = h(task.init_atoms, task.init_values, [])
    assert got[0] == 2.0 and sorted(_names(task, got[4])) == ["a ", "b "]


VISIT = """(define (domain visit) (:requirements :strips)
 (:predicates (free) (ready) (todo ?x) (seen ?x))
 (:action visit :parameters (?x) :precondition (and (free) (ready) (todo ?x))
  :effect (and (seen ?x) (not (todo ?x))))
 (:action rest :parameters () :precondition (free) :effect (and (not (free)) (not (ready)))))"""


@pytest.mark.parametrize("n, grouped", [(15, False), (16, True)])
def test_preconditions_shared_by_sixteen_actions_are_counted_as_one_fact(n, grouped):
    # n visits all need (free) and (ready); rest needs (free) too. A precondition of at least
    # 16 actions (and a quarter of them) is common; two common ones of an action form one
    # group fact. The relaxed plan is the same either way: one visit per object.
    objs = " ".join(f"o{i}" for i in range(n))
    task = _ground(VISIT, f"(define (problem p) (:domain visit) (:objects {objs})"
                          f" (:init (free) (ready) {' '.join(f'(todo o{i})' for i in range(n))})"
                          f" (:goal (and {' '.join(f'(seen o{i})' for i in range(n))})))")
    h = RelaxedPlanHeuristic(task)
    both = frozenset({task.atom_index[("free",)], task.atom_index[("ready",)]})
    assert h.groups == ([both] if grouped else [])
    assert h(task.init_atoms, task.init_values, [])[:2] == (float(n), 0.0)
