"""The plan validator: real plans pass, each kind of broken plan fails for the right reason."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.pddl import parse_domain, parse_problem
from planner.validate import Result, main, read_plan, validate

SQUIRREL = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"

# A hand-written plan for the paper's problem (its own plan does not fit the paper's tables).
PAPER_PLAN = """\
0.000: (move kenny kenny_wp toy1_wp) [10.000]
10.001: (classify kenny toy1 toy1_wp) [60.000]
70.002: (kid_give c1 kenny toy1 toy1_wp toy1_wp) [60.000]
130.003: (move kenny toy1_wp box1_wp) [10.000]
140.004: (tidy kenny toy1 box1 box1_wp) [30.000]
170.005: (move kenny box1_wp toy2_wp) [10.000]
180.006: (classify kenny toy2 toy2_wp) [60.000]
240.007: (pickup kenny toy2 toy2_wp) [60.000]
300.008: (move kenny toy2_wp box1_wp) [10.000]
310.009: (tidy kenny toy2 box1 box1_wp) [30.000]
340.010: (improve-distress c1) [10.000]
350.011: (improve-distress c3) [20.000]
370.012: (move kenny box1_wp toy3_wp) [10.000]
380.013: (classify kenny toy3 toy3_wp) [60.000]
440.014: (pickup kenny toy3 toy3_wp) [60.000]
500.015: (move kenny toy3_wp box1_wp) [10.000]
510.016: (tidy kenny toy3 box1 box1_wp) [30.000]
"""

ZENO_PLAN = """\
0.000: (board person1 plane1 city0) [0.300]
0.301: (debark person1 plane1 city0) [0.600]
0.902: (fly plane1 city0 city1) [3.424]
"""


@functools.lru_cache(maxsize=1)
def _paper():
    domain = parse_domain((SQUIRREL / "domain.pddl").read_text(), "domain.pddl")
    problem = parse_problem((SQUIRREL / "problem.pddl").read_text(), "problem.pddl", domain)
    return domain, problem


@pytest.fixture(scope="module")
def paper():
    return _paper()


def _ipc(root: Path, name: str, instance: int):
    folder = root / "ipc-2002" / name
    domain = parse_domain((folder / "domain.pddl").read_text(), "domain.pddl")
    text = (folder / "instances" / f"instance-{instance}.pddl").read_text()
    return domain, parse_problem(text, f"instance-{instance}.pddl", domain)


@pytest.fixture(scope="module")
def zeno(pddl_bench_root):
    return _ipc(pddl_bench_root, "zenotravel-time-automatic", 1)


def _edit(plan: str, old: str, new: str) -> str:
    assert old in plan, old
    return plan.replace(old, new)


def _fails(result: Result, kind: str, *words: str) -> None:
    assert not result.valid, "the broken plan was accepted"
    assert result.kind == kind, result.failure
    for w in words:
        assert w in result.failure, result.failure


def test_paper_plan_is_valid_with_duration_dependent_effects(paper):
    result = validate(*paper, PAPER_PLAN)
    assert result.valid, result.failure
    assert result.makespan == pytest.approx(540.016)
    v = result.values
    task_seconds = 450  # every task action but kid_give lowers every child's pleasure 0.002/s
    assert v[("pleasure", "c1")] == pytest.approx(0.4 - 0.002 * task_seconds + 0.3 + 0.02 * 10)
    assert v[("arousal", "c1")] == pytest.approx(0.4 + 0.3 - 0.02 * 10)
    assert v[("pleasure", "c3")] == pytest.approx(0.83 - 0.002 * task_seconds + 0.02 * 20)
    assert v[("arousal", "c3")] == pytest.approx(0.98 - 0.02 * 20)
    assert v[("pleasure", "c2")] == pytest.approx(1.0 - 0.002 * task_seconds)


def test_planner_plan_object_is_accepted(paper):
    from planner.plan import parse_ipc

    assert validate(*paper, parse_ipc(PAPER_PLAN)).valid


def test_shifted_time_breaks_the_busy_mutex(paper):
    # classify starting while move still runs: not_busy is false
    bad = _edit(PAPER_PLAN, "10.001: (classify", "5.000: (classify")
    _fails(validate(*paper, bad), "condition", "classify kenny toy1 toy1_wp", "(not_busy)")


def test_happenings_closer_than_tolerance_over_ten_are_simultaneous(paper):
    # 0.00005 after move's end is the same happening: not_busy is not yet back
    bad = _edit(PAPER_PLAN, "10.001: (classify", "10.00005: (classify")
    _fails(validate(*paper, bad), "condition", "(not_busy)")
    # the same plan passes under a tolerance that separates them
    assert validate(*paper, bad, tolerance=0.0001).valid
    # 0.0002 after is a separate happening: VAL (-t 0.001) accepts it, and so do we
    close = _edit(PAPER_PLAN, "10.001: (classify", "10.0002: (classify")
    assert validate(*paper, close).valid


def test_dropped_action_leaves_a_condition_false(paper):
    bad = _edit(PAPER_PLAN, "10.001: (classify kenny toy1 toy1_wp) [60.000]\n", "")
    _fails(validate(*paper, bad), "condition", "tidy kenny toy1 box1 box1_wp", "(classified toy1)")


def test_dropped_last_action_misses_the_goal(paper):
    bad = _edit(PAPER_PLAN, "510.016: (tidy kenny toy3 box1 box1_wp) [30.000]\n", "")
    _fails(validate(*paper, bad), "goal", "(in_box box1 toy3)")


def test_wrong_fixed_duration(paper):
    bad = _edit(PAPER_PLAN, "(move kenny kenny_wp toy1_wp) [10.000]", "(move kenny kenny_wp toy1_wp) [9.000]")
    _fails(validate(*paper, bad), "duration", "move kenny kenny_wp toy1_wp", "= ?duration 10")


def test_violated_duration_inequality(paper):
    bad = _edit(PAPER_PLAN, "(improve-distress c3) [20.000]", "(improve-distress c3) [31.000]")
    _fails(validate(*paper, bad), "duration", "improve-distress c3", "(<= ?duration 30)")
    # within the tolerance past the bound is still accepted (VAL's rule)
    ok = _edit(PAPER_PLAN, "(improve-distress c1) [10.000]", "(improve-distress c1) [0.9995]")
    ok = ok.replace("350.011: (improve-distress c3) [20.000]", "341.011: (improve-distress c3) [29.000]")
    ok_result = validate(*paper, ok)
    assert ok_result.kind != "duration", ok_result.failure


def test_without_comfort_the_task_may_not_go_on(paper):
    # c3's pleasure drifts below 0 without improve-distress: the last tidy may not start,
    # because every child must be non-negative; 1 s of comfort is just enough
    bad = _edit(PAPER_PLAN, "350.011: (improve-distress c3) [20.000]\n", "")
    _fails(validate(*paper, bad), "condition", "tidy kenny toy3", "(pleasure c3)")
    short = _edit(PAPER_PLAN, "(improve-distress c3) [20.000]", "(improve-distress c3) [1.000]")
    assert validate(*paper, short).valid


def test_simultaneous_social_actions_interfere(paper):
    # both read and delete not_busy in one happening: VAL's mutex violation
    bad = _edit(PAPER_PLAN, "350.011: (improve-distress c3)", "340.010: (improve-distress c3)")
    _fails(validate(*paper, bad), "mutex", "improve-distress c1", "improve-distress c3", "(not_busy)")


def test_unknown_action_wrong_type_and_arity(paper):
    _fails(validate(*paper, "0.000: (fly kenny a b) [1.000]"), "step", "unknown action 'fly'")
    _fails(validate(*paper, "0.000: (move kenny kenny_wp) [10.000]"), "step", "takes 3 arguments")
    _fails(validate(*paper, "0.000: (move c1 kenny_wp toy1_wp) [10.000]"), "step", "'c1' is not of type robot")
    _fails(validate(*paper, "0.000: (move kenny kenny_wp toy1_wp)"), "step", "without [duration]")


def test_zeno_plan_and_broken_invariant(zeno):
    result = validate(*zeno, ZENO_PLAN)
    assert result.valid, result.failure
    assert result.makespan == pytest.approx(4.326)
    assert result.values[("fuel", "plane1")] == pytest.approx(3956 - 678 * 4)
    # :metric minimize (+ (* 4 (total-time)) (* 0.005 (total-fuel-used))), VAL's "Final value"
    assert result.metric == pytest.approx(4 * 4.326 + 0.005 * 678 * 4)
    # flying away while person1 is still getting off: debark's over-all (at plane1 city0)
    bad = _edit(ZENO_PLAN, "0.902: (fly", "0.500: (fly")
    _fails(validate(*zeno, bad), "invariant", "debark person1 plane1 city0", "(at plane1 city0)")


def test_zeno_numeric_condition_and_fluent_duration(zeno):
    no_fuel = ZENO_PLAN + "4.327: (fly plane1 city1 city2) [4.091]\n"
    _fails(validate(*zeno, no_fuel), "condition", "(fuel plane1)", "1244")
    refuel = ZENO_PLAN + "4.327: (refuel plane1 city1) [3.000]\n"  # (10232-1244)/2904 = 3.095
    _fails(validate(*zeno, refuel), "duration", "refuel plane1 city1")
    refuel_ok = ZENO_PLAN + "4.327: (refuel plane1 city1) [3.095]\n"
    result = validate(*zeno, refuel_ok)
    assert result.valid, result.failure
    assert result.values[("fuel", "plane1")] == pytest.approx(10232)


def test_satellite_two_turns_at_once_are_mutex(pddl_bench_root):
    domain, problem = _ipc(pddl_bench_root, "satellite-time-simple-automatic", 1)
    sat, here = next(a.args for a in problem.init_atoms if a.predicate == "pointing")
    plan = (f"0.000: (turn_to {sat} star0 {here}) [5.000]\n"
            f"0.000: (turn_to {sat} star5 {here}) [5.000]\n")
    _fails(validate(domain, problem, plan), "mutex", f"(pointing {sat} {here})")
    # alone, the first turn is fine (the plan then misses its goal)
    one = plan.splitlines()[0] + "\n"
    _fails(validate(domain, problem, one), "goal", "(have_image")


def test_read_plan_reports_the_bad_line():
    from planner.pddl import PDDLError

    with pytest.raises(PDDLError, match=r"p.plan:2:1"):
        read_plan("0.0: (a b) [1]\nnot a step\n", "p.plan")
    assert read_plan("; comment\n\n1.5: (A B) [2]\n")[0].args == ("b",)


def test_command_exit_codes(tmp_path, capsys):
    good, bad, broken = tmp_path / "good.plan", tmp_path / "bad.plan", tmp_path / "broken.plan"
    good.write_text(PAPER_PLAN)
    bad.write_text(PAPER_PLAN.replace("10.001: (classify", "5.000: (classify"))
    broken.write_text("this is not a plan\n")
    d, p = str(SQUIRREL / "domain.pddl"), str(SQUIRREL / "problem.pddl")
    assert main([d, p, str(good)]) == 0
    assert "valid makespan 540.016" in capsys.readouterr().out
    assert main([d, p, str(bad)]) == 1
    assert "(not_busy)" in capsys.readouterr().out
    assert main([d, p, str(broken)]) == 2
    assert "broken.plan:1:1" in capsys.readouterr().err
    assert main([d, p, str(tmp_path / "missing.plan")]) == 2


TINY_DOMAIN = """(define (domain tiny)
(:requirements :typing :fluents :durative-actions :duration-inequalities :conditional-effects)
(:types thing)
(:predicates (on ?x - thing) (lit ?x - thing))
(:functions (level ?x - thing) (budget))
(:durative-action fill
 :parameters (?x - thing)
 :duration (and (>= ?duration 1) (<= ?duration 5))
 :condition (and (at start (>= (budget) 1)) (over all (on ?x)))
 :effect (and (at end (increase (level ?x) (* 2 ?duration)))
              (at start (scale-down (budget) 2))
              (forall (?y - thing) (when (at start (on ?y)) (at end (lit ?y))))))
(:action flip :parameters (?x - thing) :precondition (on ?x)
 :effect (and (not (on ?x)) (assign (level ?x) 0))))
"""


def _tiny(budget: float):
    domain = parse_domain(TINY_DOMAIN, "tiny.pddl")
    problem = parse_problem(f"""(define (problem p) (:domain tiny) (:objects a b - thing)
      (:init (on a) (= (level a) 1) (= (level b) 0) (= (budget) {budget}))
      (:goal (and (lit a) (> (level a) 6.99) (not (lit b)))))""", "p.pddl", domain)
    return domain, problem


def test_numeric_slack_scale_forall_when_and_instantaneous_actions():
    plan = "0.000: (fill a) [3.000]\n"
    result = validate(*_tiny(0.99995), plan)  # 5e-5 short of the bound: within VAL's slack
    assert result.valid, result.failure
    assert result.values[("level", "a")] == pytest.approx(7.0)
    assert result.values[("budget",)] == pytest.approx(0.99995 / 2)
    _fails(validate(*_tiny(0.9998), plan), "condition", "(>= (budget) 1)")
    # an instantaneous action inside fill's interval breaks its over-all (on a)
    _fails(validate(*_tiny(1), plan + "1.000: (flip a)\n"), "invariant", "(on a)")
    # after fill, flip assigns the level: the numeric goal then fails
    _fails(validate(*_tiny(1), plan + "3.001: (flip a)\n"), "goal", "(level a)")


def test_observations_change_fluents_mid_plan(paper):
    # c1 calms down too much while being comforted: improve-distress's over-all (> arousal 0)
    seen = [(345.0, ("arousal", "c1"), -0.3)]
    _fails(validate(*paper, PAPER_PLAN, observations=seen), "invariant",
           "improve-distress c1", "(arousal c1)", "observation")
    # c2 is observed unhappy: the next task action may not start
    _fails(validate(*paper, PAPER_PLAN, observations=[(200.0, ("pleasure", "c2"), -0.5)]),
           "condition", "240.007: (pickup kenny toy2 toy2_wp)", "(pleasure c2)")
    # an observation that agrees with the model changes nothing
    ok = validate(*paper, PAPER_PLAN, observations=[(600.0, ("arousal", "c2"), 0.9)])
    assert ok.valid and ok.values[("arousal", "c2")] == 0.9


@pytest.mark.parametrize("name", ["driverlog-time-simple-automatic", "driverlog-time-automatic",
                                  "satellite-time-simple-automatic", "satellite-time-automatic",
                                  "zenotravel-time-simple-automatic", "zenotravel-time-automatic"])
def test_planner_plans_for_ipc_instances_validate(pddl_bench_root, name):
    from planner.ground import ground
    from planner.search import plan

    domain, problem = _ipc(pddl_bench_root, name, 1)
    found = plan(ground(domain, problem), time_limit=20)
    result = validate(domain, problem, found)
    assert result.valid, f"{result.failure}\n{found.to_ipc()}"
    assert result.makespan == pytest.approx(found.makespan, abs=1e-6)
    # and the plan with its steps compressed onto one instant is rejected
    squashed = type(found)([type(s)(0.0, s.name, s.args, s.duration) for s in found.steps])
    assert len(found.steps) < 2 or not validate(domain, problem, squashed).valid


WRITES = """(define (domain writes) (:requirements :fluents)
(:predicates (lit) (seen ?x))
(:functions (level))
(:action on :parameters (?x) :precondition (seen ?x) :effect (lit))
(:action off :parameters (?x) :precondition (seen ?x) :effect (not (lit)))
(:action add :parameters (?x) :precondition (seen ?x) :effect (increase (level) 1))
(:action put :parameters (?x) :precondition (seen ?x) :effect (assign (level) 5)))
"""


def _writes():
    domain = parse_domain(WRITES, "writes.pddl")
    problem = parse_problem("""(define (problem p) (:domain writes) (:objects a b)
      (:init (seen a) (seen b) (= (level) 0)) (:goal (seen a)))""", "p.pddl", domain)
    return domain, problem


@pytest.mark.parametrize("first, second, kind, level", [
    # one happening may not both add and delete an atom, nor assign a fluent twice or
    # assign and increase it (VAL's write/write mutex); nothing here reads what it writes
    ("on", "off", "mutex", None), ("put", "put", "mutex", None), ("add", "put", "mutex", None),
    # the same kind of change twice commutes: no mutex
    ("on", "on", None, 0.0), ("off", "off", None, 0.0), ("add", "add", None, 2.0),
])
def test_write_write_mutex_in_one_happening(first, second, kind, level):
    plan = f"1.000: ({first} a)\n1.000: ({second} b)\n"
    result = validate(*_writes(), plan)
    if kind is None:
        assert result.valid, result.failure
        assert result.values[("level",)] == level
    else:
        _fails(result, kind, f"({first} a)", f"({second} b)", "also changes")
    # a millisecond apart they are two happenings, and both orders are fine
    apart = f"1.000: ({first} a)\n1.001: ({second} b)\n"
    assert validate(*_writes(), apart).valid


# A hand-checked plan with simultaneous independent steps (adds of one atom, increases of
# one fluent): at one instant they commute, so any order of the lines gives level 3.
SIMULTANEOUS = """\
0.000: (add a)
0.000: (add b)
0.000: (on a)
0.000: (on b)
2.000: (off a)
2.000: (off b)
3.000: (add a)
"""


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.permutations(SIMULTANEOUS.splitlines()))
def test_a_valid_plan_stays_valid_when_simultaneous_steps_are_reordered(lines):
    result = validate(*_writes(), "\n".join(lines) + "\n")
    assert result.valid, result.failure
    assert result.values[("level",)] == 3.0


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.permutations(PAPER_PLAN.splitlines()))
def test_the_paper_plan_validates_in_any_line_order(lines):
    result = validate(*_paper(), "\n".join(lines) + "\n")
    assert result.valid, result.failure
    assert result.makespan == pytest.approx(540.016)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.permutations(["1.000: (on a)", "1.000: (off b)", "0.500: (add a)"]))
def test_a_mutex_is_found_in_any_order(lines):
    _fails(validate(*_writes(), "\n".join(lines) + "\n"), "mutex", "also changes")


READS = """(define (domain reads)
(:requirements :durative-actions :fluents :conditional-effects :negative-preconditions)
(:predicates (lit) (seen ?x) (glow ?x))
(:functions (level))
(:action on :parameters (?x) :precondition (seen ?x) :effect (lit))
(:action dark :parameters (?x) :precondition (not (lit)) :effect (seen ?x))
(:action neg :parameters (?x) :precondition (> (- (level)) -1) :effect (seen ?x))
(:action add :parameters (?x) :precondition (seen ?x) :effect (increase (level) 1))
(:action shine :parameters (?x) :precondition (seen ?x)
 :effect (when (and (lit) (> (level) 0.5)) (glow ?x)))
(:durative-action hold :parameters (?x) :duration (= ?duration 2)
 :condition (and (at start (seen ?x)) (at end (lit))) :effect (at end (glow ?x))))
"""


def _reads(goal="(seen a)"):
    domain = parse_domain(READS, "reads.pddl")
    problem = parse_problem(f"""(define (problem p) (:domain reads) (:objects a b)
      (:init (seen a) (= (level) 0)) (:goal {goal}))""", "p.pddl", domain)
    return domain, problem


def test_reads_through_not_and_negation_are_mutex_with_a_write():
    # (not (lit)) reads lit; (- (level)) reads level: each clashes with a write at that instant
    result = validate(*_reads(), "1.0: (on a)\n1.0: (dark b)\n")
    assert result.failure == ("1.000: (on a) and 1.000: (dark b) interfere at 1.000: the first "
                              "changes (lit), which the second reads")
    result = validate(*_reads(), "1.0: (add a)\n1.0: (neg b)\n")
    assert result.kind == "mutex" and result.failure.endswith("changes (level), which the second reads")


def test_a_conditional_effect_needs_its_whole_condition():
    goal = "(glow a)"
    assert validate(*_reads(goal), "1.0: (on a)\n2.0: (add a)\n3.0: (shine a)\n").valid
    # level is still 0 (not above 0.5): half the condition holds, nothing glows, the goal fails
    _fails(validate(*_reads(goal), "1.0: (on a)\n3.0: (shine a)\n"), "goal", "(glow a)")
    _fails(validate(*_reads(goal), "2.0: (add a)\n3.0: (shine a)\n"), "goal", "(glow a)")


def test_at_end_conditions_and_unknown_objects_are_named():
    result = validate(*_reads(), "0.0: (hold a) [2.0]\n")
    assert (result.kind, result.failure) == (
        "condition", "0.000: (hold a) [end]: at-end condition (lit) is false")
    assert validate(*_reads(), "0.0: (hold a) [2.0]\n1.0: (on a)\n").valid
    result = validate(*_reads(), "0.0: (on zz)\n")
    assert (result.kind, result.failure) == ("step", "(on zz): unknown object 'zz'")


def test_comments_after_a_step_are_ignored():
    steps = read_plan("1.0: (on a) ; lights; on\n; nothing\n2.5: (add a)\n")
    assert [(s.time, s.name, s.args) for s in steps] == [(1.0, "on", ("a",)), (2.5, "add", ("a",))]
    assert validate(*_reads(), "1.0: (on a) ; lights\n").valid


ADL = """(define (domain adl) (:requirements :adl)
(:predicates (p ?x) (q ?x) (r))
(:action a :parameters (?x) :precondition (or (p ?x) (q ?x)) :effect (r))
(:action b :parameters (?x) :precondition (imply (p ?x) (q ?x)) :effect (r)))
"""


def test_disjunctions_and_implications_are_judged_and_explained():
    domain = parse_domain(ADL, "adl.pddl")
    problem = parse_problem("""(define (problem x) (:domain adl) (:objects o1 o2)
      (:init (p o1) (q o1) (p o2)) (:goal (r)))""", "p.pddl", domain)
    for plan in ("1.0: (a o1)\n", "1.0: (a o2)\n", "1.0: (b o1)\n"):
        assert validate(domain, problem, plan).valid, plan
    result = validate(domain, problem, "1.0: (b o2)\n")
    assert (result.kind, result.failure) == (
        "condition", "1.000: (b o2): precondition (imply (p o2) (q o2)) is false")
    empty = parse_problem("""(define (problem x) (:domain adl) (:objects o1 o2) (:init (q o2))
      (:goal (r)))""", "p.pddl", domain)
    assert validate(domain, empty, "1.0: (a o1)\n").failure == (
        "1.000: (a o1): precondition (or (p o1) (q o1)) is false")


def test_the_command_documents_its_tolerance_and_exit_status(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "VAL's -t: slack of durations; events within tolerance/10 are simultaneous" in out
    assert "exit status: 0 valid, 1 invalid, 2 bad input, 130 interrupted" in out


TOTAL = """(define (domain tt) (:requirements :fluents :adl)
(:predicates (p ?x) (r) (s)) (:functions (f) (g))
(:action m :parameters (?x) :precondition (imply (p ?x) (> (f) 0)) :effect (s))
(:action w :parameters () :precondition (r) :effect (assign (f) 2))
(:action t :parameters () :precondition (r) :effect (increase (g) (total-time))))
"""


def test_reads_inside_an_implication_and_total_time_outside_the_metric():
    d = parse_domain(TOTAL, "tt.pddl")
    p = parse_problem("""(define (problem x) (:domain tt) (:objects o)
      (:init (p o) (r) (= (f) 1) (= (g) 0)) (:goal (r)))""", "p.pddl", d)
    assert validate(d, p, "1.0: (w)\n1.0: (m o)\n").failure == (
        "1.000: (w) and 1.000: (m o) interfere at 1.000: the first changes (f), which the second reads")
    assert validate(d, p, "1.0: (t)\n").failure == (
        "1.000: (t): effect (increase (g) (total-time)) uses an undefined value "
        "((total-time) outside the metric)")
    # an instantaneous step whose precondition is false
    assert validate(*_reads(), "1.0: (on a)\n2.0: (dark b)\n").failure == (
        "2.000: (dark b): precondition (not (lit)) is false")


def test_an_observation_within_tolerance_of_an_end_is_simultaneous_with_it(paper):
    """VAL's grouping: within tolerance/10 of the end (350.010) the observation happens with
    the end, where the over-all condition no longer binds; just before, it binds."""
    from planner.validate import TOLERANCE

    end = 340.010 + 10.0
    for o, valid in ((end - TOLERANCE / 10, True), (end - TOLERANCE / 5, False)):
        seen = [(o, ("arousal", "c1"), -0.3), (end + TOLERANCE / 2, ("arousal", "c1"), 0.5)]
        r = validate(*paper, PAPER_PLAN, observations=seen)
        assert r.valid == valid, (o, r.failure)
        if not valid:
            _fails(r, "invariant", "improve-distress c1", "observation")


TANK = """(define (domain tank) (:requirements :typing :durative-actions :numeric-fluents)
 (:types tank)
 (:predicates (done ?t - tank))
 (:functions (level ?t - tank) (cap ?t - tank))
 (:action drain :parameters (?t - tank) :precondition (>= (- (level ?t)) -5) :effect (done ?t))
 (:action share :parameters (?t - tank) :precondition (>= (/ (level ?t) (cap ?t)) 0.5)
  :effect (done ?t))
 (:durative-action fill :parameters (?t - tank) :duration (<= ?duration 10)
  :condition (at start (>= (level ?t) 0)) :effect (at end (increase (level ?t) ?duration))))"""


@pytest.mark.parametrize("plan, kind, words", [
    ("0.000: (drain t1)\n", "condition",
     "0.000: (drain t1): precondition (>= (- (level t1)) -5) is false (-8 vs -5)"),
    ("0.000: (share t1)\n", "condition",
     "precondition (>= (/ (level t1) (cap t1)) 0.5) is undefined (division by zero)"),
    ("0.000: (fill t1) [0.00001]\n0.010: (drain t1)\n", "duration",
     "0.000: (fill t1) [end]: starts and ends in the same happening (duration 1e-05 is below"
     " tolerance/10)"),
])
def test_failures_name_the_arguments_undefined_values_and_too_short_actions(plan, kind, words):
    domain = parse_domain(TANK, "tank.pddl")
    problem = parse_problem("(define (problem p) (:domain tank) (:objects t1 - tank)"
                            " (:init (= (level t1) 8) (= (cap t1) 0)) (:goal (done t1)))",
                            "p.pddl", domain)
    _fails(validate(domain, problem, plan), kind, words)


def test_a_read_inside_a_timed_conjunction_is_mutex_with_a_simultaneous_write():
    domain = parse_domain("""(define (domain pump) (:requirements :durative-actions :numeric-fluents)
     (:predicates (ready) (pumped)) (:functions (level))
     (:durative-action pump :parameters () :duration (= ?duration 2)
      :condition (at start (and (ready) (>= (level) 1))) :effect (at end (pumped)))
     (:action top-up :parameters () :precondition (ready) :effect (increase (level) 1)))""",
                          "pump.pddl")
    problem = parse_problem("(define (problem p) (:domain pump) (:init (ready) (= (level) 1))"
                            " (:goal (pumped)))", "p.pddl", domain)
    assert validate(domain, problem, "0.000: (pump) [2.000]\n0.001: (top-up)\n").valid
    _fails(validate(domain, problem, "0.000: (pump) [2.000]\n0.000: (top-up)\n"), "mutex", "(level)")


def test_a_condition_is_written_back_as_pddl_text():
    from planner.pddl import ast
    from planner.validate import cond_text

    c = ast.Or((ast.And((ast.Atom("robot_at", ("kenny", "w1")), ast.Not(ast.Atom("busy")))),
                ast.Atom("done")))
    assert cond_text(c) == "(or (and (robot_at kenny w1) (not (busy))) (done))"
