"""The reconstructed squirrel_emotion domain: it parses, the paper's problem is solved and
its plan validates, generated problems are solvable by construction (or reported unsolvable)."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.domains.squirrel_emotion import generate as gen
from planner.ground import ground
from planner.pddl import ast, parse_domain, parse_problem
from planner.search import plan
from planner.validate import validate

HERE = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"

PAPER_ACTIONS = {"move", "classify", "pickup", "tidy", "kid_give", "accommodate-distress",
                 "improve-distress", "accommodate-sadness", "improve-sadness", "improve-boredom",
                 "maintain-happiness", "improve-introvert"}


@pytest.fixture(scope="module")
def paper():
    domain = parse_domain((HERE / "domain.pddl").read_text(), "domain.pddl")
    return domain, parse_problem((HERE / "problem.pddl").read_text(), "problem.pddl", domain)


def _parse(domain_text: str, problem_text: str):
    domain = parse_domain(domain_text, "generated-domain.pddl")
    return domain, parse_problem(problem_text, "generated-problem.pddl", domain)


def test_files_are_what_the_generator_renders():
    assert (HERE / "domain.pddl").read_text() == gen.domain_text(3)
    assert (HERE / "problem.pddl").read_text() == gen.paper_problem_text()


def test_domain_has_the_papers_actions_and_problem_its_values(paper):
    domain, problem = paper
    assert {a.name for a in domain.actions} == PAPER_ACTIONS
    assert all(isinstance(a, ast.DurativeAction) for a in domain.actions)
    social = domain.action("accommodate-distress")
    assert {(d.op, d.expr.value) for d in social.duration} == {(">=", 1.0), ("<=", 30.0)}
    values = {(f.name, *f.args): v for f, v in problem.init_fluents.items()}
    assert values[("pleasure", "c1")] == 0.4 and values[("dominance", "c1")] == 0.45
    assert values[("arousal", "c3")] == 0.98 and values[("pleasure", "c2")] == 1.0
    assert {a.args[1] for a in _atoms(problem.goal)} == {"toy1", "toy2", "toy3"}


def _atoms(c):
    if isinstance(c, ast.And):
        for p in c.parts:
            yield from _atoms(p)
    elif isinstance(c, ast.Atom):
        yield c


def test_task_actions_wait_for_every_child(paper):
    domain, _ = paper
    gen_domain, _ = _parse(gen.domain_text(5), gen.generate(2, 5)[1])
    for d, n in ((domain, 3), (gen_domain, 5)):
        text = repr(d.action("tidy").condition)
        for c in gen.child_names(n):
            for f in ("pleasure", "arousal", "dominance"):
                assert f"FluentRef(name='{f}', args=('{c}',))" in text


def test_paper_problem_is_solved_and_the_plan_validates(paper):
    from planner.ground import ground
    from planner.search import plan

    result_plan = plan(ground(*paper), time_limit=20)
    result = validate(*paper, result_plan)
    assert result.valid, result.failure + "\n" + result_plan.to_ipc()
    names = [s.name for s in result_plan.steps]
    assert names.count("tidy") == 3
    assert result.makespan == pytest.approx(result_plan.makespan, abs=1e-6)


def test_the_witness_plan_of_the_paper_problem_validates(paper):
    inst = gen.Instance(["toy1", "toy2", "toy3"], ["box1"], dict.fromkeys(["toy1", "toy2", "toy3"], "box1"),
                        gen.PAPER_CHILDREN, {"box1": "box1_wp"})
    result = validate(*paper, gen.witness_plan(inst))
    assert result.valid, result.failure


@pytest.mark.parametrize(("toys", "children", "boxes"), [(1, 1, 1), (3, 3, 1), (6, 4, 2), (12, 5, 3)])
def test_generated_problems_parse_and_are_solvable_by_construction(toys, children, boxes):
    for seed in range(5):
        domain, problem = _parse(*gen.generate(toys, children, boxes, seed))
        assert len([o for o in problem.objects if o.types == ("object",)]) == toys
        assert len(domain.constants) == children
        inst = gen.instance(toys, children, boxes, seed)
        for p, a, d in inst.children.values():
            assert all(0 <= v <= 1 and v != 0.5 for v in (p, a, d))
            assert d >= 0.5 or d >= a
        result = validate(domain, problem, gen.witness_plan(inst))
        assert result.valid, f"seed {seed}: {result.failure}"


def test_generator_is_deterministic_and_seeds_differ():
    assert gen.generate(5, 4, 2, seed=3) == gen.generate(5, 4, 2, seed=3)
    assert gen.generate(5, 4, 2, seed=3)[1] != gen.generate(5, 4, 2, seed=4)[1]


def test_unsolvable_problem_is_reported_unsolvable():
    from planner.ground import ground
    from planner.search import Unsolvable, plan

    domain, problem = _parse(*gen.generate(3, 3, 1, seed=0, unsolvable=True))
    assert not any(a.predicate == "box_at" for a in problem.init_atoms)
    with pytest.raises(Unsolvable):
        plan(ground(domain, problem), time_limit=30)
    # and the witness plan of the same instance now fails on the missing box
    inst = gen.instance(3, 3, 1, seed=0, unsolvable=True)
    result = validate(domain, problem, gen.witness_plan(inst))
    assert not result.valid and "(box_at box1 box1_wp)" in result.failure


def test_generator_command_writes_both_files(tmp_path):
    assert gen.main(["--toys", "4", "--children", "3", "--seed", "2", "--witness", str(tmp_path)]) == 0
    parsed = _parse((tmp_path / "domain.pddl").read_text(), (tmp_path / "problem.pddl").read_text())
    assert validate(*parsed, (tmp_path / "witness.plan").read_text()).valid
    with pytest.raises(ValueError):
        gen.generate(0, 3)


# The paper's plan (its Fig. "A possible plan"), verbatim.
PAPER_FIGURE_PLAN = """\
0.000: (move kenny kenny_wp toy1_wp)  [10.000]
10.001: (classify kenny toy1 toy1_wp)  [60.000]
70.002: (kid_give c1 kenny toy1 toy1_wp toy1_wp)  [60.000]
130.003: (move kenny toy1_wp toy3_wp)  [10.000]
140.004: (classify kenny toy3 toy3_wp)  [60.000]
200.005: (accomodate-distress c1)  [30.000]
230.006: (move kenny toy3_wp box1_wp)  [10.000]
240.007: (tidy kenny toy1 box1 box1_wp)  [30.000]
270.008: (improve-distress c3)  [30.000]
300.009: (kid_give c3 kenny toy3 box1_wp toy3_wp)  [60.000]
360.010: (tidy kenny toy3 box1 box1_wp)  [30.000]
390.011: (improve-distress c2)  [30.000]
420.012: (improve-sadness c1)  [10.000]
430.013: (move kenny box1_wp toy2_wp)  [10.000]
440.014: (classify kenny toy2 toy2_wp)  [60.000]
500.015: (improve-sadness c1)  [10.000]
510.016: (pickup kenny toy2 toy2_wp)  [60.000]
570.017: (improve-sadness c1)  [10.000]
580.018: (move kenny toy2_wp box1_wp)  [10.000]
590.019: (tidy kenny toy2 box1 box1_wp)  [30.000]
"""


def test_the_papers_own_plan_fails_where_the_readme_says(paper):
    result = validate(*paper, PAPER_FIGURE_PLAN)
    assert result.kind == "step" and "accomodate-distress" in result.failure
    fixed = validate(*paper, PAPER_FIGURE_PLAN.replace("accomodate", "accommodate"))
    assert fixed.kind == "condition" and fixed.time == pytest.approx(270.008)
    assert "(improve-distress c3)" in fixed.failure and "(<= (pleasure c3) 0.4)" in fixed.failure


@pytest.mark.parametrize("fraction", [0.3, 0.6])
def test_replanning_mid_execution_validates_as_a_whole(paper, fraction):
    """Execute the prefix, observe c1's arousal low, replan: prefix + new plan must be valid."""
    from planner.ground import ground
    from planner.plan import Plan
    from planner.search import plan
    from planner.state import State

    task = ground(*paper)
    first = plan(task, time_limit=20)
    cut = first.makespan * fraction
    started = [s for s in sorted(first.steps, key=lambda s: s.time) if s.time <= cut]
    state = State.initial(task)
    for s in started:
        state = state.advance(task, s.time).start(task, s.name, s.args, s.duration, s.time)
    state = state.advance(task, cut).set_fluent(("arousal", "c1"), -0.3)
    rest = plan(task, state=state, time_limit=20)
    assert all(s.time >= cut - 1e-9 for s in rest.steps)
    whole = Plan(started + list(rest.steps))
    result = validate(*paper, whole, observations=[(cut, ("arousal", "c1"), -0.3)])
    assert result.valid, f"{result.failure}\n{whole.to_ipc()}"
    assert result.values[("arousal", "c1")] >= -1e-4  # a task action started after the repair


def test_continuous_variant_drifts_over_time_and_closes_the_session():
    text, problem_text = gen.generate(3, 3, 1, seed=1, continuous=True, session=500)
    assert text != gen.domain_text(3) and gen.generate(3, 3, 1, seed=1)[0] == gen.domain_text(3)
    domain, problem = _parse(text, problem_text)
    assert problem.timed_literals == (ast.TimedLiteral(500.0, ast.Atom("session_open"), False),)
    move = domain.action("move")
    drift = [e for e in move.effects if isinstance(e, ast.ForallEffect)
             and isinstance(e.effects[0], ast.ContinuousEffect)]
    assert {e.effects[0].fluent.name for e in drift} == {"pleasure", "arousal"}
    # a social action's child changes by the strategy's rate alone: its own drift is cancelled
    task = ground(domain, problem)
    a = task.action_index[("improve-sadness", ("c1",))]
    net: dict = {}
    for f, r in a.rates:
        net[task.fluents[f]] = net.get(task.fluents[f], 0.0) + r[1]
    assert net[("pleasure", "c1")] == pytest.approx(gen.RATE["++"])
    assert net[("arousal", "c1")] == pytest.approx(0.0)
    assert net[("pleasure", "c2")] == pytest.approx(-gen.WAIT_RATE)


def test_continuous_variant_is_planned_before_the_session_ends_and_not_after():
    domain, problem = _parse(*gen.generate(3, 3, 1, seed=1, continuous=True))
    p = plan(ground(domain, problem), time_limit=20.0)
    result = validate(domain, problem, p)
    assert result.valid and p.makespan < 3 * gen.SESSION_PER_TOY
    # the same plan with the session closing 10 s before its end breaks an over-all condition
    short = gen.generate(3, 3, 1, seed=1, continuous=True, session=p.makespan - 10)[1]
    late = validate(domain, parse_problem(short, "short.pddl", domain), p)
    assert not late.valid and late.kind == "invariant" and "(session_open)" in late.failure
    # a smaller goal: the planner chooses which toys to sort (here 1 of 3)
    text, one = gen.generate(3, 3, 1, seed=1, continuous=True, at_least=1)
    assert "(:goal (>= (sorted) 1))" in one


def test_fixed_social_duration_domain_is_solved_and_valid():
    from planner.ground import ground
    from planner.search import plan

    dt, pt = gen.generate(3, 3, 1, 1, social_duration=25)
    assert dt.count("(= ?duration 25)") == len(gen.SOCIAL)
    assert "(<= ?duration 30)" not in dt
    domain = parse_domain(dt, "d")
    problem = parse_problem(pt, "p", domain)
    p = plan(ground(domain, problem), time_limit=20.0)
    social = [s for s in p.steps if s.args and s.args[0].startswith("c") and len(s.args) == 1]
    assert all(s.duration == 25 for s in social)
    assert validate(domain, problem, p.to_ipc()).valid
