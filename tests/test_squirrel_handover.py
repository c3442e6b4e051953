"""The handover recipe: valid plans shorter than the witness, helps early, none when stuck."""

from __future__ import annotations

import pytest

from planner.domains.squirrel_emotion import generate as gen
from planner.domains.squirrel_emotion import handover
from planner.pddl import parse_domain, parse_problem
from planner.plan import parse_ipc
from planner.validate import validate


def _problem(toys, children, boxes, seed):
    dt, pt = gen.generate(toys, children, boxes, seed)
    domain = parse_domain(dt, "generated-domain.pddl")
    return domain, parse_problem(pt, "generated-problem.pddl", domain)


@pytest.mark.parametrize("toys, children, boxes, seed", [(3, 4, 1, 6), (6, 5, 1, 1), (9, 3, 2, 4), (12, 5, 2, 1)])
def test_handover_plan_is_valid_and_shorter_than_the_witness(toys, children, boxes, seed):
    inst = gen.instance(toys, children, boxes, seed)
    text = handover.handover_plan(inst)
    assert text is not None
    result = validate(*_problem(toys, children, boxes, seed), text)
    assert result.valid, result.failure
    witness = validate(*_problem(toys, children, boxes, seed), gen.witness_plan(inst))
    assert result.makespan < witness.makespan - 10.0
    assert "kid_give" in [s.name for s in parse_ipc(text).steps]


def test_a_tour_leaves_toys_for_the_children_and_visits_each_once():
    inst = gen.instance(12, 5, 2, 1)
    steps = parse_ipc(handover._variant(inst, 0)).steps
    moves = [s for s in steps if s.name == "move"]
    gives = [s for s in steps if s.name == "kid_give"]
    assert len(gives) >= 5
    assert all(s.args[3] != s.args[4] for s in gives)  # brought to the box, not fetched at the toy
    # a toy handed over saves the witness's move back to its box (two moves a toy there)
    assert len(moves) <= 2 * 12 - len(gives) + 2
    assert len({s.args[2] for s in moves if s.args[2].startswith("toy")}) == 12


def test_early_helps_are_tried_and_the_shortest_split_is_kept():
    # helps at the end of the tour come too late to save the helpers' repairs
    inst = gen.instance(9, 5, 1, 2)
    tour = handover._makespan(handover._variant(inst, 0))
    best = handover._makespan(handover.handover_plan(inst))
    assert best < tour - 100.0
    assert best <= min(handover._makespan(t) for t in (handover._variant(inst, k) for k in range(10)) if t)


def test_a_bored_child_is_lifted_to_dominance_one_half_then_repaired_faster():
    # c1 bored (low everything) and repaired long before the tour's helps; c2 cannot help
    toys = ["toy1", "toy2", "toy3", "toy4"]
    inst = gen.Instance(toys, ["box1"], dict.fromkeys(toys, "box1"), {"c1": (0.0, 0.1, 0.2), "c2": (1.0, 1.0, 1.0)},
                        {"box1": "box1_wp"})
    text = handover._variant(inst, 0)
    steps = sorted(parse_ipc(text).steps, key=lambda s: s.time)
    boredom = [s for s in steps if s.name == "improve-boredom"]
    sadness = [s for s in steps if s.name in ("improve-sadness", "improve-distress")]
    # improve-boredom (0.01 a second) until dominance is 0.5, then the strategies at 0.02
    assert boredom and sadness and boredom[-1].time < sadness[0].time
    assert sum(s.duration for s in boredom) == pytest.approx((0.5 - 0.2) / 0.01, abs=0.002)
    domain = parse_domain(gen.domain_text(2), "d.pddl")
    problem = parse_problem(gen.problem_text("p", inst.toys, inst.boxes, inst.goal, inst.children), "p.pddl", domain)
    result = validate(domain, problem, text)
    assert result.valid, result.failure


def test_no_plan_when_no_strategy_applies():
    # low pleasure and dominance, high arousal: no social action's emotion matches
    inst = gen.Instance(["toy1"], ["box1"], {"toy1": "box1"}, {"c1": (0.0, 0.9, 0.2)}, {"box1": "box1_wp"})
    assert handover.handover_plan(inst) is None


def test_generator_command_writes_the_handover_plan(tmp_path):
    assert gen.main(["--toys", "4", "--children", "3", "--seed", "2", "--handover", str(tmp_path)]) == 0
    domain = parse_domain((tmp_path / "domain.pddl").read_text(), "domain.pddl")
    problem = parse_problem((tmp_path / "problem.pddl").read_text(), "problem.pddl", domain)
    assert validate(domain, problem, (tmp_path / "handover.plan").read_text()).valid


def test_the_tours_first_toy_is_handed_over_where_it_stands_and_carried():
    inst = gen.instance(6, 5, 1, 1)
    plain = min(handover._makespan(t) for t in (handover._variant(inst, k) for k in range(7)) if t)
    carried = min((t for t in (handover._variant(inst, k, carry=True) for k in range(7)) if t),
                  key=handover._makespan)
    assert handover._makespan(carried) < plain - 20.0
    assert handover._makespan(handover.handover_plan(inst)) <= handover._makespan(carried)
    steps = sorted(parse_ipc(carried).steps, key=lambda s: s.time)

    def carried_on(k):  # handed over at its own waypoint, then the robot goes on to another toy
        if steps[k].name != "kid_give" or steps[k].args[3] != steps[k].args[4]:
            return False
        nxt = next(s for s in steps[k:] if s.name in ("move", "tidy"))
        return nxt.name == "move" and nxt.args[2].startswith("toy")
    assert any(carried_on(k) for k in range(len(steps)))
    domain, problem = _problem(6, 5, 1, 1)
    assert validate(domain, problem, carried).valid


def test_repairs_come_in_few_long_actions_not_many_short_ones():
    inst = gen.instance(12, 5, 1, 1)
    best = handover.handover_plan(inst)
    lazy = min((t for t in (handover._variant(inst, k, c) for k in range(13) for c in (False, True)) if t),
               key=handover._makespan)
    assert handover._makespan(best) <= handover._makespan(lazy) + 1e-6
    assert len(best.splitlines()) < 0.6 * len(lazy.splitlines())
    result = validate(*_problem(12, 5, 1, 1), best)
    assert result.valid, result.failure
