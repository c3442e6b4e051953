"""The modelling features beyond PDDL 2.1's core, end to end and piece by piece.

ADL conditions and conditional effects, timed initial literals (PDDL 2.2),
``at start``/``at end`` duration constraints and linear continuous change: each has a
small domain in ``tests/pddl_features``; every solvable problem must be planned and
its plan accepted by the validator (and by the ground checker), and hand-made broken
plans must be rejected for the right reason.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.ground import ground
from planner.pddl import PDDLError, ast, load, parse_domain, parse_problem
from planner.search import Unsolvable, plan
from planner.search.schedule import check, happenings_of
from planner.validate import validate

FEATURES = Path(__file__).parent / "pddl_features"
SOLVABLE = ["adl-1", "adl-2", "durations-1", "durations-2", "tils-1", "tils-2", "continuous-1", "continuous-2"]


def _load(name: str):
    return load(FEATURES / f"{name.split('-')[0]}-domain.pddl", FEATURES / f"{name}.pddl")


@pytest.mark.parametrize("name", SOLVABLE)
def test_feature_problems_are_solved_with_valid_plans(name):
    domain, problem = _load(name)
    task = ground(domain, problem)
    p = plan(task, time_limit=20.0)
    result = validate(domain, problem, p)
    assert result.valid, (result.failure, p.to_ipc())
    assert check(task, happenings_of(task, p)) is None
    assert abs(result.makespan - p.makespan) < 1e-6


def test_anytime_keeps_every_feature_plan_valid():
    domain, problem = _load("tils-2")
    seen = []
    p = plan(ground(domain, problem), time_limit=2.0, anytime=True, on_plan=seen.append)
    assert all(validate(domain, problem, q).valid for q in seen)
    assert p.makespan <= seen[0].makespan


def test_a_window_closed_too_early_is_unsolvable():
    domain, problem = _load("tils-closed")
    with pytest.raises(Unsolvable):
        plan(ground(domain, problem), time_limit=20.0)


# ------------------------------------------------------------------ validator verdicts


def _verdict(name: str, text: str):
    domain, problem = _load(name)
    return validate(domain, problem, text)


def test_adl_exists_in_imply_refuses_a_locked_room_without_its_key():
    r = _verdict("adl-1", "0.000: (wipe hall) [3.000]\n3.001: (move hall kitchen) [5.000]\n"
                          "8.002: (move kitchen store) [5.000]\n")
    assert not r.valid and r.kind == "condition" and "imply" in r.failure


def test_adl_forall_names_the_room_that_is_not_clean():
    r = _verdict("adl-1", "0.000: (wipe hall) [3.000]\n3.001: (move hall kitchen) [5.000]\n"
                          "8.002: (pick key kitchen) [2.000]\n10.003: (seal kitchen) [2.000]\n")
    assert not r.valid and r.kind == "condition" and "(clean kitchen)" in r.failure


def test_conditional_end_effect_lights_the_room_it_enters():
    # wiping needs the room lit: only the move's conditional end effect lights the kitchen
    ok = _verdict("adl-1", "0.000: (wipe hall) [3.000]\n3.001: (move hall kitchen) [5.000]\n"
                           "8.002: (pick key kitchen) [2.000]\n8.002: (wipe kitchen) [3.000]\n"
                           "11.003: (seal kitchen) [2.000]\n")
    assert ok.valid
    # the conditional start effect: leaving the unclean (locked) store makes the robot dusty
    prefix = ("0.000: (wipe hall) [3.000]\n3.001: (move hall kitchen) [5.000]\n"
              "8.002: (pick key kitchen) [2.000]\n8.002: (wipe kitchen) [3.000]\n"
              "11.003: (move kitchen store) [5.000]\n16.004: (move store kitchen) [5.000]\n")
    dusty = _verdict("adl-1", prefix + "21.005: (seal kitchen) [2.000]\n")
    assert not dusty.valid and "(dusty)" in dusty.failure
    assert _verdict("adl-1", prefix + "21.005: (wipe kitchen) [3.000]\n24.006: (seal kitchen) [2.000]\n").valid


def test_timed_literals_open_and_close_the_shop():
    early = _verdict("tils-1", "0.000: (go-to-shop) [5.000]\n5.001: (buy bread) [3.000]\n")
    assert not early.valid and early.kind == "invariant" and "(open)" in early.failure
    late = _verdict("tils-1", "0.000: (go-to-shop) [5.000]\n12.001: (buy bread) [3.000]\n"
                              "28.000: (buy milk) [3.000]\n31.001: (go-home) [5.000]\n")
    assert not late.valid and late.kind == "invariant" and "at 30.000" in late.failure
    good = _verdict("tils-1", "0.000: (go-to-shop) [5.000]\n12.001: (buy bread) [3.000]\n"
                              "26.000: (buy milk) [3.000]\n29.001: (go-home) [5.000]\n")
    assert good.valid


def test_timed_literal_after_the_plan_still_counts_for_the_goal(tmp_path):
    domain, problem = _load("tils-1")
    text = (FEATURES / "tils-1.pddl").read_text().replace("(at 30 (not (open)))", "(at 30 (not (home)))")
    problem = parse_problem(text, "p.pddl", domain)
    r = validate(domain, problem, "0.000: (go-to-shop) [5.000]\n12.001: (buy bread) [3.000]\n"
                                  "15.002: (buy milk) [3.000]\n18.003: (go-home) [5.000]\n")
    assert not r.valid and r.kind == "goal"
    p = plan(ground(domain, problem), time_limit=20.0)  # the planner knows: go home after 30
    assert validate(domain, problem, p).valid and p.makespan > 30


def test_at_end_duration_constraint_reads_the_end_state():
    alone = _verdict("durations-1", "0.000: (cook soup) [8.000]\n")
    assert not alone.valid and alone.kind == "duration" and "(patience)" in alone.failure
    helped = _verdict("durations-1", "0.000: (cook soup) [8.000]\n0.000: (entertain) [1.000]\n")
    assert helped.valid  # patience is 6 at the start, 9 when the cooking ends
    short = _verdict("durations-1", "0.000: (cook soup) [7.000]\n0.000: (entertain) [1.000]\n")
    assert not short.valid and short.kind == "duration" and "(cook-time soup)" in short.failure


def test_continuous_change_breaks_an_over_all_condition_inside_the_interval():
    over = _verdict("continuous-1", "0.000: (charge base) [20.000]\n")  # 30 + 5 * 20 > 100
    assert not over.valid and over.kind == "invariant" and "(battery)" in over.failure
    full = _verdict("continuous-1", "0.000: (charge base) [14.000]\n14.001: (drive base x) [10.000]\n"
                                    "24.002: (drive x y) [15.000]\n")
    assert full.valid and full.values[("battery",)] == pytest.approx(100 - 50)
    empty = _verdict("continuous-1", "0.000: (drive base x) [10.000]\n10.001: (drive x y) [15.000]\n")
    assert not empty.valid and empty.kind == "condition"


# ------------------------------------------------------------------ parser and grounding


ADL = """(define (domain d) (:requirements :adl :typing)
 (:types thing) (:constants a b - thing)
 (:predicates (p ?x - thing) (q ?x - thing) (fixed ?x - thing) (done))
 (:action act :parameters (?x - thing)
  :precondition (and (or (p ?x) (q ?x)) (imply (fixed ?x) (q ?x))
                     (forall (?y - thing) (not (and (p ?y) (q ?y)))) (not (= ?x b)))
  :effect (and (done) (when (exists (?y - thing) (q ?y)) (p ?x))))
 (:action clear :parameters (?x - thing) :precondition (q ?x) :effect (not (q ?x))))"""


def test_parser_builds_adl_nodes_and_the_new_problem_parts():
    d = parse_domain(ADL, "d.pddl")
    pre = d.action("act").precondition
    assert isinstance(pre.parts[0], ast.Or) and isinstance(pre.parts[1], ast.Imply)
    assert isinstance(pre.parts[2], ast.Quantified) and pre.parts[2].kind == "forall"
    p = parse_problem("(define (problem x) (:domain d) (:init (p a) (at 5.5 (q b)) (at 7 (not (p a))))"
                      " (:goal (done)))", "p.pddl", d)
    assert p.timed_literals == (ast.TimedLiteral(5.5, ast.Atom("q", ("b",))),
                                ast.TimedLiteral(7.0, ast.Atom("p", ("a",)), False))
    dur, _ = _load("durations-1")
    assert [c.when for c in dur.action("cook").duration] == ["start", "end"]
    cont, _ = _load("continuous-1")
    rate = [e for e in cont.action("charge").effects if isinstance(e, ast.ContinuousEffect)]
    assert rate == [ast.ContinuousEffect("increase", ast.FluentRef("battery"), ast.FluentRef("charge-rate"))]


@pytest.mark.parametrize("bad, words", [
    ("(decrease (battery) (* #t #t))", "continuous change other than"),
    ("(at end (decrease (battery) (* #t 2)))", "expected a number or a fluent, found '#t'"),
])
def test_bad_continuous_effects_are_refused_with_a_position(bad, words):
    text = (FEATURES / "continuous-domain.pddl").read_text().replace("(decrease (battery) (* #t (drain)))", bad)
    with pytest.raises(PDDLError, match=words):
        parse_domain(text, "c.pddl")


def test_grounding_folds_static_parts_and_keeps_the_rest_as_a_formula():
    d = parse_domain(ADL, "d.pddl")
    p = parse_problem("(define (problem x) (:domain d) (:init (fixed a) (q a)) (:goal (done)))", "p.pddl", d)
    task = ground(d, p)
    acts = {a.args: a for a in task.actions if a.name == "act"}
    assert set(acts) == {("a",)}  # (not (= ?x b)) leaves one binding
    cond = acts[("a",)].start.condition
    qa = task.atom_index[("q", "a")]
    assert qa in cond.pos  # (imply (fixed a) (q a)) with static (fixed a) is just (q a)
    assert cond.formula is not None and cond.formula[0] == "and"  # the forall over both things
    pa, pb, qb = (task.atom_index[k] for k in (("p", "a"), ("p", "b"), ("q", "b")))
    assert cond.test(frozenset({qa}), ())
    assert not cond.test(frozenset({qa, pa}), ())  # (and (p a) (q a)) breaks the forall
    assert cond.test(frozenset({qa, pb}), ()) and not cond.test(frozenset({qa, pb, qb}), ())
    (guard, _), = acts[("a",)].start.effect.conditional
    assert guard.formula == ("or", ("a", qa), ("a", qb)) or guard.formula == ("or", ("a", qb), ("a", qa))


def test_timed_literal_atoms_are_not_static():
    domain, problem = _load("tils-1")
    task = ground(domain, problem)
    assert "open" in task.fluent_predicates and [t for t, _ in task.tils] == [12.0, 30.0]
    assert any(a.name == "buy" for a in task.actions)  # reachable only through the literal


def test_a_condition_judged_at_the_start_is_read_by_the_start_happening():
    # the move's (when (at start (not (clean hall))) ...) reads (clean hall) at 3.000, where
    # the wipe's end writes it: one happening, so VAL's mutex rule refuses it (found by the bench)
    r = _verdict("adl-1", "0.000: (wipe hall) [3.000]\n3.000: (move hall kitchen) [5.000]\n"
                          "8.002: (pick key kitchen) [2.000]\n8.002: (wipe kitchen) [3.000]\n"
                          "11.003: (seal kitchen) [2.000]\n")
    assert not r.valid and r.kind == "mutex" and "(clean hall)" in r.failure


def test_regrounding_from_a_surprising_state_keeps_a_disjunctive_goal():
    from planner.search.search import regrounded
    from planner.state import State

    domain, problem = _load("adl-2")
    task = ground(domain, problem)
    assert task.goal.formula is not None  # (not (and (at a) (dusty)))
    state = State.initial(task)
    state = State(0.0, state.atoms | {("in", "k1", "a")}, state.fluents)  # k1 fell into room a
    new = regrounded(task, state)
    assert new is not task and ("in", "k1", "a") in new.atom_index
    at_a, dusty = new.atom_index[("at", "a")], new.atom_index[("dusty",)]
    goal_atoms = frozenset(new.goal.pos)
    assert new.goal.test(goal_atoms | {at_a}, new.init_values)
    assert not new.goal.test(goal_atoms | {at_a, dusty}, new.init_values)
    p = plan(task, time_limit=10.0, state=state)
    assert new.goal.test(*_end_state(new, p, state))


def _end_state(task, p, state):
    from planner.search.schedule import happenings_of
    from planner.task import apply

    atoms = frozenset(task.atom_index[a] for a in state.atoms)
    values = task.init_values
    for h in sorted(happenings_of(task, p), key=lambda h: h.time):
        a = task.actions[h.action]
        atoms, values = apply((a.end if h.kind == "end" else a.start).effect, atoms, values, h.duration)
    return atoms, values


def test_non_linear_continuous_change_is_refused_not_approximated():
    from planner.ground import GroundingError

    text = (FEATURES / "continuous-domain.pddl").read_text().replace(
        "(increase (battery) (* (charge-rate) #t))", "(increase (battery) (* (battery) #t))")
    domain = parse_domain(text, "c.pddl")
    problem = parse_problem((FEATURES / "continuous-1.pddl").read_text(), "p.pddl", domain)
    with pytest.raises(GroundingError, match="non-linear"):
        ground(domain, problem)
    r = validate(domain, problem, "0.000: (charge base) [2.000]\n")
    assert not r.valid and r.kind == "unsupported" and "(battery)" in r.failure


SHELF = """(define (domain shelf)
 (:requirements :typing :durative-actions :numeric-fluents :universal-preconditions
                :negative-preconditions :disjunctive-preconditions)
 (:types book)
 (:predicates (dusted ?b - book) (shelved))
 (:functions (level))
 (:action dust :parameters (?b - book) :precondition (not (dusted ?b)) :effect (dusted ?b))
 (:action bump :parameters () :precondition (or (< (level) 2) (shelved))
  :effect (increase (level) 1))
 (:durative-action shelve :parameters () :duration (= ?duration 3)
  :condition (and (forall (?b - book) (at start (dusted ?b))) (at start (not (= (level) 1))))
  :effect (at end (shelved))))"""


def test_a_forall_over_timed_conditions_and_a_negated_equality_ground_and_validate():
    """``(forall (?b) (at start ...))`` above the timing, and ``(not (= (level) 1))``, which
    grounds to a disjunction (< or >): the ground task, the planner and the validator agree."""
    domain = parse_domain(SHELF, "shelf.pddl")
    problem = parse_problem("(define (problem p) (:domain shelf) (:objects b1 b2 - book)"
                            " (:init (= (level) 1)) (:goal (shelved)))", "p.pddl", domain)
    task = ground(domain, problem)
    shelve = next(a for a in task.actions if a.name == "shelve").start.condition
    dusted = frozenset(task.atom_index[("dusted", b)] for b in ("b1", "b2"))
    one = frozenset({task.atom_index[("dusted", "b1")]})
    assert [shelve.test(atoms, (level,)) for atoms, level in
            [(dusted, 2.0), (dusted, 0.0), (dusted, 1.0), (one, 2.0)]] == [True, True, False, False]
    p = plan(task, time_limit=10.0)
    assert validate(domain, problem, p).valid and check(task, happenings_of(task, p)) is None
    steps = "0.000: (dust b1)\n0.001: (dust b2)\n0.002: (bump)\n0.003: (shelve) [3.000]\n"
    assert validate(domain, problem, steps).valid
    no_bump = validate(domain, problem, steps.replace("0.002: (bump)\n", ""))
    assert no_bump.kind == "condition" and "(not (= (level) 1))" in no_bump.failure
    undusted = validate(domain, problem, steps.replace("0.001: (dust b2)\n", ""))
    assert undusted.kind == "condition" and "at-start condition (dusted b2) is false" in undusted.failure
