"""Grounding: static folding, types (either), forall/when, equality, reachability."""

from __future__ import annotations

import math

import pytest

from planner.ground import GroundingError, ground
from planner.pddl import load, parse_domain, parse_problem
from planner.task import apply

DOMAIN = """
(define (domain g)
 (:requirements :typing :durative-actions :numeric-fluents :equality :conditional-effects)
 (:types place thing - object robot - thing)
 (:predicates (at ?x - thing ?p - place) (road ?a ?b - place) (lit ?p - place) (seen ?p - place))
 (:functions (dist ?a ?b - place) (energy ?r - robot))
 (:durative-action go
  :parameters (?r - robot ?a ?b - place)
  :duration (= ?duration (dist ?a ?b))
  :condition (and (at start (at ?r ?a)) (at start (road ?a ?b)) (over all (not (= ?a ?b)))
                  (at start (>= (energy ?r) (dist ?a ?b))))
  :effect (and (at start (not (at ?r ?a))) (at end (at ?r ?b))
               (at end (decrease (energy ?r) (dist ?a ?b)))
               (at end (forall (?p - place) (when (lit ?p) (seen ?p))))))
 (:durative-action light
  :parameters (?r - robot ?p - place)
  :duration (= ?duration 1)
  :condition (over all (at ?r ?p))
  :effect (at end (lit ?p))))
"""
PROBLEM = """
(define (problem g1) (:domain g)
 (:objects r - robot a b c d - place box - thing)
 (:init (at r a) (road a b) (road b c) (road a a) (road c d) (= (dist a b) 3) (= (dist b c) 4)
        (= (dist a a) 0) (= (energy r) 10))
 (:goal (seen c)))
"""


@pytest.fixture()
def task():
    d = parse_domain(DOMAIN, "g.pddl")
    return ground(d, parse_problem(PROBLEM, "g1.pddl", d))


def test_static_folding_and_equality(task):
    names = sorted(a.label() for a in task.actions if a.name == "go")
    # no road, undefined distance (c d) or a == b: those never exist; all three places can be lit
    assert names == ["(go r a b)", "(go r b c)"]
    go = task.action_index[("go", ("r", "a", "b"))]
    assert go.duration == (("=", ("c", 3.0)),)
    assert task.fluents == [("energy", "r")]
    assert go.start.condition.num == ((">=", ("-", ("f", 0), ("c", 3.0))),)


def test_forall_when_effects_are_expanded(task):
    go = task.action_index[("go", ("r", "a", "b"))]
    conds = go.end.effect.conditional
    assert len(conds) == 4  # one (when (lit ?p) (seen ?p)) per place
    lit_c = task.atom_index[("lit", "c")]
    seen_c = task.atom_index[("seen", "c")]
    atoms = frozenset({lit_c, task.atom_index[("at", "r", "b")]})
    after, values = apply(go.end.effect, atoms, task.init_values, 3.0)
    assert seen_c in after and values == (7.0,)


def test_reachability_prunes_unreachable(task):
    # the robot can never reach d (no distance), so lighting d is pruned
    assert ("light", ("r", "d")) not in task.action_index
    assert ("light", ("r", "c")) in task.action_index


def test_either_types_and_numeric_domains(pddl_bench_root):
    base = pddl_bench_root / "ipc-2002" / "zenotravel-time-automatic"
    d, p = load(base / "domain.pddl", base / "instances" / "instance-2.pddl")
    task = ground(d, p)
    assert ("fuel", "plane1") in task.fluent_index and ("total-fuel-used",) in task.fluent_index
    assert not any(f[0] == "distance" for f in task.fluents)  # static: folded into actions
    refuel = next(a for a in task.actions if a.name == "refuel")
    lo, hi = task.duration_bounds(refuel, task.init_values)
    assert lo == hi and lo > 0
    assert any(a.name == "board" for a in task.actions)  # (at ?x - (either person aircraft) ?c)


def test_undefined_fluent_is_nan_and_fails_conditions():
    d = parse_domain(DOMAIN, "g.pddl")
    task = ground(d, parse_problem(PROBLEM.replace("(= (energy r) 10)", ""), "g1.pddl", d))
    assert math.isnan(task.init_values[0])
    go = task.action_index[("go", ("r", "a", "b"))]
    assert not go.start.condition.test(task.init_atoms, task.init_values)


def test_conditional_effect_judged_at_start_takes_effect_at_end():
    """(when (at start c) (at end e)): a private atom remembers at the start whether c held."""
    from planner.task import apply

    text = DOMAIN.replace("(at end (forall (?p - place) (when (lit ?p) (seen ?p))))",
                          "(when (at start (lit ?b)) (at end (seen ?b)))")
    d = parse_domain(text, "g.pddl")
    task = ground(d, parse_problem(PROBLEM, "g1.pddl", d))
    go = next(a for a in task.actions if a.name == "go")
    (start_guard, start_eff), = go.start.effect.conditional
    token = next(iter(start_eff.add))
    assert task.atoms[token][0] == "when#" and token in go.end.effect.delete
    seen = task.atom_index[("seen", go.args[2])]
    lit = task.atom_index[("lit", go.args[2])]
    atoms, values = apply(go.start.effect, frozenset({lit}), task.init_values, 1.0)
    atoms, values = apply(go.end.effect, atoms - {lit}, values, 1.0)  # lit gone by the end
    assert seen in atoms and token not in atoms
    atoms, values = apply(go.start.effect, frozenset(), task.init_values, 1.0)
    atoms, values = apply(go.end.effect, atoms | {lit}, values, 1.0)  # lit only by the end
    assert seen not in atoms
    with pytest.raises(GroundingError, match="over all"):
        ground(parse_domain(DOMAIN.replace("(at end (forall (?p - place) (when (lit ?p) (seen ?p))))",
                                           "(when (over all (lit ?b)) (at end (seen ?b)))"), "g.pddl"),
               parse_problem(PROBLEM, "g1.pddl", d))


def test_a_duration_read_from_a_fluent_interferes_with_writes_to_it():
    domain = parse_domain("""(define (domain speed) (:requirements :durative-actions :fluents)
     (:predicates (done) (fast))
     (:functions (pace) (level))
     (:durative-action run :parameters () :duration (= ?duration (pace))
      :condition (at start (fast)) :effect (at end (done)))
     (:action tune :parameters () :precondition (fast) :effect (assign (pace) 2))
     (:action fill :parameters () :precondition (fast) :effect (increase (level) 1))
     (:action dim :parameters () :precondition (fast) :effect (assign (level) (- 3))))""", "s.pddl")
    problem = parse_problem("""(define (problem p) (:domain speed) (:init (fast) (= (pace) 5)
      (= (level) 0)) (:goal (done)))""", "p.pddl", domain)
    task = ground(domain, problem)
    run, tune, fill, dim = (task.action_index[(n, ())] for n in ("run", "tune", "fill", "dim"))
    pace = task.fluent_index[("pace",)]
    assert pace in run.start.reads_fluents  # the duration is read when run starts
    assert run.start.interferes(tune.start) and tune.start.interferes(run.start)
    assert not run.start.interferes(fill.start)
    # (- 3) folds to the constant -3
    atoms, values = apply(dim.start.effect, task.init_atoms, task.init_values, 0.0)
    assert values[task.fluent_index[("level",)]] == -3.0


def test_an_empty_goal_grounds_to_an_empty_condition():
    d = parse_domain("""(define (domain one) (:predicates (lit))
     (:action light :parameters () :precondition (not (lit)) :effect (lit)))""", "one.pddl")
    task = ground(d, parse_problem("(define (problem p) (:domain one) (:init) (:goal (and)))",
                                   "p.pddl", d))
    assert (task.goal.pos, task.goal.neg, task.goal.num) == (frozenset(), frozenset(), ())
    assert task.goal.test(task.init_atoms, task.init_values)


ADL_G = """(define (domain g4) (:requirements :adl :durative-actions :fluents)
 (:constants k)
 (:predicates (p ?x) (q) (lit ?x))
 (:functions (f))
 (:action a :parameters () :precondition (or (p k) (q)) :effect (lit k))
 (:action b :parameters () :precondition (not (and (p k) (q))) :effect (q))
 (:action c :parameters () :precondition (forall (?y) (p ?y)) :effect (q))
 (:durative-action w :parameters () :duration (= ?duration 2) :condition (over all (> (f) 0))
  :effect (at end (q)))
 (:action set :parameters () :precondition (q) :effect (assign (f) 1)))"""
ADL_P = """(define (problem x) (:domain g4) (:objects o) (:init (p k) (= (f) 1))
 (:goal (lit k)))"""


def test_static_folding_of_or_not_and_forall_and_constants_in_effects():
    d = parse_domain(ADL_G, "g4.pddl")
    task = ground(d, parse_problem(ADL_P, "p.pddl", d))
    # (p k) holds and never changes: a's (or (p k) (q)) is true; b's (not (and (p k) (q)))
    # is (not (q)); c's (forall (?y) (p ?y)) is false, since (p o) is: c is pruned
    assert [x.name for x in task.actions] == ["a", "b", "w", "set"]
    a, b = task.action_index[("a", ())], task.action_index[("b", ())]
    q, lit_k = task.atom_index[("q",)], task.atom_index[("lit", "k")]
    assert (a.start.condition.pos, a.start.condition.neg, a.start.condition.formula) == (
        frozenset(), frozenset(), None)
    assert b.start.condition.neg == frozenset({q}) and not b.start.condition.pos
    assert a.start.effect.add == frozenset({lit_k})


def test_an_over_all_read_interferes_at_both_ends():
    d = parse_domain(ADL_G, "g4.pddl")
    task = ground(d, parse_problem(ADL_P, "p.pddl", d))
    w, s = task.action_index[("w", ())], task.action_index[("set", ())]
    f = task.fluent_index[("f",)]
    assert f in w.start.reads_fluents and f in w.end.reads_fluents
    assert w.start.interferes(s.start) and w.end.interferes(s.start)


def test_a_conditional_effect_before_its_condition_is_refused_by_name():
    text = ADL_G.replace(":effect (at end (q)))", ":effect (when (at end (q)) (at start (lit k))))")
    d = parse_domain(text, "g4.pddl")
    with pytest.raises(GroundingError) as e:
        ground(d, parse_problem(ADL_P, "p.pddl", d))
    assert str(e.value) == ("g4.pddl:8: action 'w': conditional effect with an 'over all' "
                            "condition, or whose condition comes after its effect, is not supported")


def test_imply_grounds_to_a_disjunction_and_negated_constants_fold():
    d = parse_domain("""(define (domain d) (:requirements :adl :fluents)
     (:predicates (p) (q) (r)) (:functions (level))
     (:action a :parameters () :precondition (and (imply (p) (q)) (>= (level) (- 3))) :effect (r))
     (:action never :parameters () :precondition (> (- 3) 0) :effect (r))
     (:action b :parameters () :precondition (r) :effect (and (not (p)) (q) (increase (level) 1))))""",
                     "d.pddl")
    task = ground(d, parse_problem("(define (problem x) (:domain d) (:init (p) (= (level) 0))"
                                   " (:goal (r)))", "p.pddl", d))
    assert sorted(a.name for a in task.actions) == ["a", "b"]  # (> (- 3) 0) is statically false
    cond = task.action_index[("a", ())].start.condition
    p, q = task.atom_index[("p",)], task.atom_index[("q",)]
    assert cond.formula == ("or", ("na", p), ("a", q))
    assert cond.num == ((">=", ("-", ("f", task.fluent_index[("level",)]), ("c", -3.0))),)
    truth = {(x, y): cond.test(frozenset(a for a, on in ((p, x), (q, y)) if on), (0.0,))
             for x in (False, True) for y in (False, True)}
    assert truth == {(False, False): True, (False, True): True, (True, False): False, (True, True): True}


def test_total_time_outside_the_metric_is_refused_by_name():
    d = parse_domain("""(define (domain d) (:requirements :fluents) (:predicates (r))
     (:action a :parameters () :precondition (< (total-time) 10) :effect (r)))""", "d.pddl")
    with pytest.raises(GroundingError, match="unsupported expression"):
        ground(d, parse_problem("(define (problem x) (:domain d) (:init) (:goal (r)))", "p.pddl", d))
