"""IPC plan text and the pddl-plan command: output, JSON, exit codes, one-line errors."""

from __future__ import annotations

import json

import pytest

from planner.cli import EXIT_PLAN, EXIT_TIMEOUT, EXIT_UNSOLVABLE, plan_main
from planner.errors import EXIT_INPUT_ERROR
from planner.plan import Plan, PlanFormatError, Step, fmt, parse_ipc

DOMAIN = """(define (domain lamp)
 (:requirements :typing :durative-actions)
 (:types room)
 (:predicates (at ?r - room) (door ?a ?b - room) (lit ?r - room))
 (:durative-action walk :parameters (?a ?b - room) :duration (= ?duration 2.5)
  :condition (and (at start (at ?a)) (at start (door ?a ?b)))
  :effect (and (at start (not (at ?a))) (at end (at ?b))))
 (:durative-action switch :parameters (?r - room) :duration (= ?duration 1)
  :condition (over all (at ?r)) :effect (at end (lit ?r))))
"""
PROBLEM = """(define (problem p) (:domain lamp) (:objects hall kitchen - room)
 (:init (at hall) (door hall kitchen)) (:goal (and (lit kitchen) (lit hall))))
"""


def test_ipc_format_round_trip():
    p = Plan([Step(12.005, "move", ("kenny", "toy1_wp", "box1_wp"), 10.0), Step(0.0, "noop", ())])
    text = p.to_ipc()
    assert text.splitlines() == ["0.000: (noop)", "12.005: (move kenny toy1_wp box1_wp) [10.000]"]
    assert parse_ipc(text).steps == sorted(p.steps, key=lambda s: s.time)
    assert fmt(4.870129870) == "4.870130" and fmt(2.5) == "2.500"
    assert p.makespan == pytest.approx(22.005)


def test_plan_parse_errors_name_the_line():
    with pytest.raises(PlanFormatError, match="plan.txt:2:"):
        parse_ipc("0.000: (a) [1]\n1.0 (b) [2]\n", "plan.txt")
    assert len(parse_ipc("; comment\n\n0: (A B) [1.5] ; tail\n")) == 1


@pytest.fixture()
def files(tmp_path):
    (tmp_path / "d.pddl").write_text(DOMAIN)
    (tmp_path / "p.pddl").write_text(PROBLEM)
    return tmp_path


def test_cli_prints_a_valid_plan(files, capsys):
    rc = plan_main([str(files / "d.pddl"), str(files / "p.pddl"), "--time-limit", "2"])
    out, err = capsys.readouterr()
    assert rc == EXIT_PLAN
    steps = parse_ipc(out).steps
    assert [s.name for s in steps].count("switch") == 2 and "walk" in [s.name for s in steps]
    walk = next(s for s in steps if s.name == "walk")
    hall = next(s for s in steps if s.args == ("hall",))
    assert walk.time >= hall.time + 1 + 0.001 - 1e-9  # over-all (at hall), then epsilon
    assert "makespan=" in err


def test_cli_json(files, capsys):
    assert plan_main([str(files / "d.pddl"), str(files / "p.pddl"), "--first", "--json"]) == EXIT_PLAN
    doc = json.loads(capsys.readouterr().out)
    assert doc["makespan"] > 0 and {s["action"] for s in doc["steps"]} == {"walk", "switch"}


def test_cli_unsolvable(files, capsys):
    (files / "p2.pddl").write_text(PROBLEM.replace("(door hall kitchen)", ""))
    assert plan_main([str(files / "d.pddl"), str(files / "p2.pddl")]) == EXIT_UNSOLVABLE
    assert "unsolvable" in capsys.readouterr().err


def test_cli_bad_input_is_one_line(files, capsys):
    (files / "bad.pddl").write_text(PROBLEM.replace("(at hall)", "(at attic)"))
    assert plan_main([str(files / "d.pddl"), str(files / "bad.pddl")]) == EXIT_INPUT_ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("pddl-plan: ") and "bad.pddl:2:" in err and "attic" in err
    assert plan_main([str(files / "d.pddl"), str(files / "missing.pddl")]) == EXIT_INPUT_ERROR


def test_cli_timeout(pddl_bench_root, capsys):
    base = pddl_bench_root / "ipc-2002" / "satellite-time-simple-automatic"
    rc = plan_main([str(base / "domain.pddl"), str(base / "instances" / "instance-6.pddl"),
                    "--time-limit", "0"])
    assert rc == EXIT_TIMEOUT
    assert "timeout" in capsys.readouterr().err


def test_cli_anytime_writes_each_improvement(tmp_path, capsys):
    # the paper's problem: the search's plan, then shorter ones from post-optimisation
    from pathlib import Path

    here = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"
    prefix = tmp_path / "plan"
    rc = plan_main([str(here / "domain.pddl"), str(here / "problem.pddl"), "--out", str(prefix),
                    "--patience", "1", "--time-limit", "20"])
    assert rc == EXIT_PLAN
    out, err = capsys.readouterr()
    found = sorted(tmp_path.glob("plan.*"), key=lambda p: int(p.suffix[1:]))
    improvements = [ln for ln in err.splitlines() if ln.startswith(";; plan ")]
    assert len(found) == len(improvements) >= 2
    spans = [parse_ipc(p.read_text()).makespan for p in found]
    assert spans == sorted(spans, reverse=True) and spans[-1] < spans[0]
    assert parse_ipc(out).makespan == spans[-1] and found[-1].read_text() == out


def test_cli_first_stops_at_the_first_plan(tmp_path, capsys):
    from pathlib import Path

    here = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"
    prefix = tmp_path / "plan"
    rc = plan_main([str(here / "domain.pddl"), str(here / "problem.pddl"), "--first", "--out", str(prefix)])
    assert rc == EXIT_PLAN
    assert [p.name for p in tmp_path.iterdir()] == ["plan.1"]


def test_cli_seed_plan_bad_input_and_an_invalid_seed(tmp_path, capsys):
    from pathlib import Path

    here = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"
    d, p = str(here / "domain.pddl"), str(here / "problem.pddl")
    binary = tmp_path / "bin.plan"
    binary.write_bytes(b"\xf6\x00 not a plan")
    assert plan_main([d, p, "--first", "--seed-plan", str(binary)]) == EXIT_INPUT_ERROR
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bin.plan:1:1: not UTF-8" in err[0]
    wrong = tmp_path / "wrong.plan"
    wrong.write_text("0.000: (tidy kenny toy1 box1 box1_wp) [30.000]\n")  # nothing held yet
    assert plan_main([d, p, "--first", "--seed-plan", str(wrong)]) == EXIT_PLAN
    out, err = capsys.readouterr()
    assert "wrong.plan: seed plan ignored" in err and parse_ipc(out).makespan > 0
