"""Parser: the supported PDDL 2.1 fragment, positioned errors, refused features."""

from __future__ import annotations

import pytest

from planner.pddl import PDDLError, ast, load, parse_domain, parse_problem

SOCIAL = """
(define (domain social)
 (:requirements :typing :durative-actions :duration-inequalities :numeric-fluents
                :negative-preconditions :equality :conditional-effects)
 (:types child robot - agent  toy)
 (:constants c1 c2 - child)
 (:predicates (busy) (happy ?c - child) (near ?a - (either robot child) ?t - toy))
 (:functions (pleasure ?c - child) (clock))
 (:durative-action comfort
  :parameters (?c - child)
  :duration (and (>= ?duration 1) (<= ?duration 30))
  :condition (and (at start (not (busy))) (over all (< (pleasure ?c) 1))
                  (at end (not (= ?c c2))))
  :effect (and (at start (busy)) (at end (not (busy)))
               (at end (increase (pleasure ?c) (* ?duration 0.01)))
               (at end (when (> (pleasure ?c) 0.5) (happy ?c)))
               (at end (forall (?t - toy) (not (near ?c ?t))))
               (at start (decrease clock 1))))
 (:action cheer :parameters (?c - child) :precondition (and (happy ?c) (>= (pleasure ?c) 0))
  :effect (and (assign (pleasure ?c) 1) (scale-up (clock) 2))))
"""

PROBLEM = """
(define (problem p) (:domain social)
 (:objects kenny - robot t1 t2 - toy)
 (:init (near kenny t1) (= (pleasure c1) -0.5) (= (pleasure c2) 0.25) (= (clock) 0))
 (:goal (and (happy c1) (>= (pleasure c1) 0.2)))
 (:metric minimize (total-time)))
"""


def test_social_domain_roundtrip():
    d = parse_domain(SOCIAL, "social.pddl")
    assert d.name == "social"
    assert d.types["child"] == ("agent",) and d.types["agent"] == ("object",)
    assert [c.name for c in d.constants] == ["c1", "c2"]
    assert d.predicates["near"][0].types == ("robot", "child")
    comfort = d.action("comfort")
    assert isinstance(comfort, ast.DurativeAction)
    assert [c.op for c in comfort.duration] == [">=", "<="]
    whens = [e.when for e in comfort.effects]
    assert whens == ["start", "end", "end", "end", "end", "start"]
    inc = comfort.effects[2].effect
    assert inc == ast.NumericEffect("increase", ast.FluentRef("pleasure", ("?c",)),
                                    ast.BinaryOp("*", ast.DurationVar(), ast.Number(0.01)))
    assert isinstance(comfort.effects[3].effect, ast.WhenEffect)
    assert isinstance(comfort.effects[4].effect, ast.ForallEffect)
    assert comfort.effects[5].effect.fluent == ast.FluentRef("clock")
    conds = comfort.condition.parts
    assert [c.when for c in conds] == ["start", "all", "end"]
    assert conds[2].condition == ast.Not(ast.Atom("=", ("?c", "c2")))
    cheer = d.action("cheer")
    assert isinstance(cheer, ast.Action) and cheer.effects[1].op == "scale-up"
    p = parse_problem(PROBLEM, "p.pddl", d)
    assert p.init_fluents[ast.FluentRef("pleasure", ("c1",))] == -0.5
    assert p.metric == ast.Metric("minimize", ast.TotalTime())
    assert p.goal.parts[1] == ast.Comparison(">=", ast.FluentRef("pleasure", ("c1",)), ast.Number(0.2))


@pytest.mark.parametrize("bad, where, words", [
    ("(:predicates (busy) (busy2", (7, 1), "'(' is never closed"),
    ("(:predicates (busy) (happy ?c - child))(:action a :parameters (?x) :precondition (sad ?x))", (7, 82), "unknown predicate 'sad'"),
    ("(:predicates (busy))(:action a :parameters () :precondition (imply (busy)))", (7, 61), "'imply' takes two arguments"),
    ("(:predicates (busy))(:action a :parameters () :precondition (busy ?y))", (7, 67), "undeclared variable '?y'"),
    ("(:predicates (p ?x))(:action a :parameters (?x) :precondition (p ?x ?x))", (7, 63), "predicate 'p' takes 1 arguments, got 2"),
    ("(:predicates (p ?x - kid))", (1, 1), "unknown type 'kid'"),
    ("(:derived (p) (q))", (7, 1), "unsupported feature: derived predicates (:derived)"),
    ("(:predicates (p))(:durative-action a :parameters () :duration (> ?duration 1) "
     ":condition (at start (p)) :effect (at end (p)))", (7, 63),
     "expected (= ?duration E), (<= ?duration E) or (>= ?duration E)"),
    ("(:predicates (p))(:functions (f))(:action a :parameters () :precondition (> (f) ?duration) "
     ":effect (p))", (7, 81), "'?duration' outside a durative action"),
    ("(:functions (f) - child)", (7, 17),
     "unsupported feature: object fluents (function type other than number)"),
    ("(:predicates (p))(:durative-action a :parameters () :duration (= ?duration 1) "
     ":condition (at begin (p)) :effect (at end (p)))", (7, 90),
     "a durative action's condition needs 'at start', 'over all' or 'at end'"),
    ("(:predicates (p))(:action a :parameters () :precondition (p) :effect (forall ?x (p)))",
     (7, 78), "expected (VARIABLES), found '?x'"),
    ("(:predicates (p))(:action a :parameters () :precondition (p) :effect (p))) (extra)",
     (7, 76), "text after the definition"),
    ("(:predicates (p))(:functions (f))(:action a :parameters () :precondition (> (f) (g)) "
     ":effect (p))", (7, 81), "unknown function 'g'"),
    ("(:predicates (p))((:action))", (7, 19), "expected a keyword, found a list"),
    ("(:predicates (p))(:action a :parameters ((?x)) :precondition (p) :effect (p))", (7, 42),
     "expected a name, found a list"),
    ("(:predicates (p))(:durative-action a :parameters () :duration (= 5 ?duration) "
     ":condition (at start (p)) :effect (at end (p)))", (7, 66),
     "a duration constraint must start with ?duration"),
    ("(:predicates (p))(:durative-action a :parameters () :duration (<= ?duration (+ 1 (- ?duration))) "
     ":condition (at start (p)) :effect (at end (p)))", (7, 77),
     "a duration constraint's bound cannot use ?duration"),
    ("(:predicates (p ?x))(:action a :parameters (?y) :precondition (p (q)) :effect (p ?y))",
     (7, 66),
     "expected a term, found a list"),
    ("(:predicates (p)) oops", (7, 19), "expected a section, found 'oops'"),
])
def test_errors_carry_line_and_column(bad, where, words):
    text = "(define (domain d)\n (:requirements :strips :typing)\n (:types child)\n\n\n\n" + bad + ")"
    with pytest.raises(PDDLError) as e:
        parse_domain(text, "bad.pddl")
    assert (e.value.line, e.value.column) == where, str(e.value)
    assert str(e.value) == f"bad.pddl:{where[0]}:{where[1]}: {words}"


FLUENT_HEAD = ("(define (domain d)\n (:requirements :strips :typing :durative-actions :fluents "
               ":duration-inequalities :continuous-effects)\n (:types child)\n\n\n\n")


@pytest.mark.parametrize("bad, where, words", [
    ("(:predicates (p))(:action a :parameters () (p))", (7, 44),
     "expected an action keyword, found a list"),
    ("(:predicates (p))(:durative-action a :parameters () :duration (at begin (= ?duration 1)) "
     ":condition (at start (p)) :effect (at end (p)))", (7, 63),
     "expected (at start DURATION-CONSTRAINT) or (at end ...)"),
    ("(:functions f)", (7, 13), "expected (FUNCTION ?args), found 'f'"),
    ("(:predicates p)", (7, 14), "expected (PREDICATE ?args), found 'p'"),
    ("(:predicates (p))(:action a :parameters () :precondition (p) :effect (not (p) (p)))",
     (7, 70), "'not' takes one argument"),
    ("(:predicates (p))(:action a :parameters () :precondition (p) :effect (increase 5 1))",
     (7, 70), "'increase' must change a fluent"),
    ("(:predicates (p))(:action a :parameters () :precondition (p) :effect (forall (?x)))",
     (7, 70), "expected (forall (VARS) EFFECT)"),
    ("(:predicates (p))(:action a :parameters (?x) :precondition (> ?x 1) :effect (p))", (7, 63),
     "variable '?x' used as a number (object fluents are not supported)"),
    ("(:predicates (p))(:functions (f))(:action a :parameters (?x) :precondition (> (f ?x) 1) "
     ":effect (p))", (7, 79), "function 'f' takes 0 arguments, got 1"),
    ("(:predicates (p))(:functions (f))(:durative-action a :parameters () :duration (= ?duration 1) "
     ":condition (at start (p)) :effect (increase (f) (* #t #t)))", (7, 143),
     "unsupported feature: continuous change other than #t, (* #t E) or (* E #t)"),
    ("(:predicates (p))(:action a :parameters () :precondition (imply (p) (p) (p)) :effect (p))",
     (7, 58), "'imply' takes two arguments"),
    ("(:predicates (p))(:functions (f))(:action a :parameters () :precondition (> (f)) "
     ":effect (p))", (7, 74), "'>' takes two arguments"),
    ("(:predicates (p))(:functions (f))(:action a :parameters () :precondition (p) "
     ":effect (increase (f)))", (7, 86), "'increase' takes two arguments"),
])
def test_more_errors_carry_line_and_column(bad, where, words):
    with pytest.raises(PDDLError) as e:
        parse_domain(FLUENT_HEAD + bad + ")", "bad.pddl")
    assert str(e.value) == f"bad.pddl:{where[0]}:{where[1]}: {words}"


def test_duration_constraints_at_start_and_at_end():
    d = parse_domain(FLUENT_HEAD + "(:predicates (p))(:durative-action a :parameters () :duration "
                     "(and (at end (<= ?duration 3)) (>= ?duration 1)) :condition (at start (p)) "
                     ":effect (at end (p))))", "d.pddl")
    assert d.action("a").duration == (ast.DurationConstraint("<=", ast.Number(3.0), "end"),
                                      ast.DurationConstraint(">=", ast.Number(1.0), "start"))


def test_comments_and_bare_fluents():
    # a comment on the last line, with no newline after it, ends the text cleanly
    d = parse_domain("(define (domain d) (:requirements :fluents) (:predicates (p))\n"
                     " (:functions (f)) ; the budget\n"
                     " (:action a :parameters () :precondition (> f 1) :effect (increase f 1)))\n"
                     "; end", "d.pddl")
    a = d.action("a")
    assert a.precondition == ast.Comparison(">", ast.FluentRef("f", ()), ast.Number(1.0))
    assert a.effects[0] == ast.NumericEffect("increase", ast.FluentRef("f", ()), ast.Number(1.0))


def test_problem_fields_and_default_source():
    d = parse_domain("(define (domain d) (:predicates (p)))", "d.pddl")
    p = parse_problem("(define (problem q) (:domain d) (:requirements :typing) (:init (p))"
                      " (:goal (p)))", domain=d)
    assert (p.name, p.domain_name, p.requirements, p.source) == ("q", "d", (":typing",), "<problem>")
    assert p.init_atoms == (ast.Atom("p", ()),)
    with pytest.raises(PDDLError, match=r"^<problem>:1:57: unknown or unsupported problem section ':bogus'$"):
        parse_problem("(define (problem q) (:domain d) (:init (p)) (:goal (p)) (:bogus))")


@pytest.mark.parametrize("req", [":derived-predicates", ":preferences", ":frobnicate"])
def test_unsupported_requirements_are_refused_by_name(req):
    with pytest.raises(PDDLError, match=req):
        parse_domain(f"(define (domain d) (:requirements {req}))", "d.pddl")


def test_problem_errors():
    d = parse_domain(SOCIAL, "social.pddl")
    with pytest.raises(PDDLError, match="unknown object or constant 'toy9'"):
        parse_problem(PROBLEM.replace("(near kenny t1)", "(near kenny toy9)"), "p.pddl", d)
    with pytest.raises(PDDLError, match="timed initial fluents"):
        parse_problem(PROBLEM.replace("(near kenny t1)", "(at 10 (= (clock) 3))"), "p.pddl", d)
    with pytest.raises(PDDLError, match="unknown predicate 'nosuch'"):
        parse_problem(PROBLEM.replace("(near kenny t1)", "(at 10 (not (nosuch)))"), "p.pddl", d)
    with pytest.raises(PDDLError, match="not 'social'"):
        parse_problem(PROBLEM.replace("(:domain social)", "(:domain other)"), "p.pddl", d)
    with pytest.raises(PDDLError, match="p.pddl:4:82: expected a number"):
        parse_problem(PROBLEM.replace("(= (clock) 0)", "(= (clock) zero)"), "p.pddl", d)
    with pytest.raises(PDDLError, match=r"^p.pddl:4:71: expected \(= \(FLUENT \.\.\.\) NUMBER\)$"):
        parse_problem(PROBLEM.replace("(= (clock) 0)", "(= (clock))"), "p.pddl", d)
    with pytest.raises(PDDLError, match="p.pddl:4:74: '\\?duration' outside a durative action"):
        parse_problem(PROBLEM.replace("(= (clock) 0)", "(= ?duration 0)"), "p.pddl", d)


def test_a_problem_without_its_domain_still_reads_its_fluents():
    p = parse_problem("(define (problem q) (:domain d) (:objects t1) "
                      "(:init (= (fuel t1) 5) (= budget 2)) (:goal (p)))")
    assert p.init_fluents == {ast.FluentRef("fuel", ("t1",)): 5.0,
                              ast.FluentRef("budget", ()): 2.0}


def test_all_ipc2002_files_parse(pddl_bench_root):
    folders = sorted((pddl_bench_root / "ipc-2002").glob("*/"))
    assert len(folders) == 6
    for folder in folders:
        for i in (1, 20):
            d, p = load(folder / "domain.pddl", folder / "instances" / f"instance-{i}.pddl")
            assert d.actions and p.goal and p.objects
            assert all(isinstance(a, ast.DurativeAction) for a in d.actions)


def test_a_closing_parenthesis_too_many_is_named_where_it_stands():
    with pytest.raises(PDDLError, match=r"^d.pddl:1:20: unbalanced '\)'$"):
        parse_domain("(define (domain d)))", "d.pddl")
