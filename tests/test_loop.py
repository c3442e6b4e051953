"""The execution loop on a toy model: dispatch, triggers, faults, determinism."""

from __future__ import annotations

import json

import pytest

from planner.loop import (
    EventLog,
    FailureSpec,
    Loop,
    LoopConfig,
    NoPlan,
    Observation,
    SimClock,
    Step,
    StreamLost,
    WallClock,
    WorldState,
    make_clock,
    read_events,
    simulate,
)
from planner.loop.model import END, OVER_ALL, START

EPS = 0.001


class ToyModel:
    """Sort ``toys``; work needs every child's arousal >= 0 throughout; cheer raises arousal."""

    def __init__(self, toys=("t1", "t2", "t3"), arousal=None, work=10.0, cheer=10.0):
        self.toys = tuple(toys)
        self.arousal = dict(arousal or {"c1": 0.4, "c2": 0.8})
        self.work, self.cheer = work, cheer
        self.unsolvable = 0          # how many plan() calls to refuse
        self.refusal = "timeout"     # and why (a proof, "unsolvable", stops the loop)
        self.calls = 0

    def initial_state(self):
        atoms = {("not_busy",)} | {("todo", t) for t in self.toys}
        fluents = {}
        for c, a in self.arousal.items():
            fluents[("arousal", c)] = a
            fluents[("pleasure", c)] = 0.5
        return WorldState(atoms, fluents)

    def goal(self):
        return frozenset(self.toys)

    def children(self):
        return sorted(self.arousal)

    def check(self, state, step, when):
        if step.name == "work":
            if when == START:
                if ("not_busy",) not in state.atoms:
                    return "(not_busy)"
                if ("todo", step.args[0]) not in state.atoms:
                    return f"(todo {step.args[0]})"
            if when in (START, OVER_ALL):
                for c in self.children():
                    if state.fluents[("arousal", c)] < 0:
                        return f"(>= (arousal {c}) 0)"
        elif step.name == "cheer" and when == START and ("not_busy",) not in state.atoms:
            return "(not_busy)"
        return None

    def apply(self, state, step, when):
        if when == START:
            state.atoms.discard(("not_busy",))
            return
        state.atoms.add(("not_busy",))
        if step.name == "work":
            state.atoms.discard(("todo", step.args[0]))
            state.atoms.add(("done", step.args[0]))
            for c in self.children():
                state.fluents[("pleasure", c)] -= 0.05
        else:
            key = ("arousal", step.args[0])
            state.fluents[key] = min(1.0, state.fluents[key] + 0.5)

    def goal_reached(self, state, goal):
        return all(("done", t) in state.atoms for t in goal)

    def plan(self, state, running, goal, now):
        self.calls += 1
        if self.unsolvable > 0:
            self.unsolvable -= 1
            raise NoPlan(self.refusal, "told to fail")
        t = now
        for r in sorted(running, key=lambda s: s.end):
            self.apply(state, r, END)
            t = max(t, r.end + EPS)
        steps = []
        arousal = {c: state.fluents[("arousal", c)] for c in self.children()}
        for c in self.children():
            while arousal[c] < 0:
                steps.append(Step(t, "cheer", (c,), self.cheer))
                t += self.cheer + EPS
                arousal[c] += 0.5
        for toy in sorted(goal):
            if ("done", toy) not in state.atoms:
                steps.append(Step(t, "work", (toy,), self.work))
                t += self.work + EPS
        return steps

    def safe_steps(self, state, now):
        if ("not_busy",) not in state.atoms:
            return []
        child = min(self.children(), key=lambda c: state.fluents[("arousal", c)])
        return [Step(now, "cheer", (child,), self.cheer)]


class ScriptedSensor:
    """Delivers prepared items when the loop's clock reaches their time; ends at ``end``."""

    def __init__(self, child, items, end):
        self.child = child
        self.items = sorted(items, key=lambda i: i.t)
        self.end = end
        self.polled = 0
        self.raise_at = None

    @property
    def done(self):
        return self.polled >= 1 and self._t >= self.end

    _t = -1.0

    def poll(self, t):
        self.polled += 1
        self._t = t
        if self.raise_at is not None and t >= self.raise_at:
            raise KeyboardInterrupt
        out = []
        while self.items and self.items[0].t <= t + 1e-9:
            out.append(self.items.pop(0))
        return out


def obs(t, child, value, confidence=0.9):
    return Observation(t, child, "arousal", value, confidence)


def lost(t, child):
    return StreamLost(t, child, "file ended early")


def run(model, sensors=(), failures=(), path=None, **config):
    log = EventLog(path)
    loop = Loop(model, SimClock(), log, sensors, LoopConfig(**config),
                [FailureSpec.parse(f) for f in failures])
    summary = loop.run()
    log.close()
    return loop, log, summary


def types(log, *wanted):
    return [e for e in log.events if e["type"] in wanted]


def test_plan_is_dispatched_in_order_and_completes():
    loop, log, summary = run(ToyModel())
    dispatched = [e["action"] for e in types(log, "dispatch")]
    assert dispatched == ["(work t1)", "(work t2)", "(work t3)"]
    assert summary["completed"] and summary["completion_time"] == pytest.approx(30.002)
    assert summary["replans"] == {"initial": 1} and summary["replan_count"] == 0
    assert log.events[-1]["type"] == "summary"


def test_low_arousal_observations_lead_to_cheering_before_the_task_goes_on():
    sensor = ScriptedSensor("c1", [obs(12.0, "c1", -0.9), obs(13.0, "c1", -0.9)], end=20.0)
    loop, log, summary = run(ToyModel(), [sensor])
    # belief 0.4 + 0.9 * (-0.9 - 0.4) = -0.77 at 12 s: off the prediction by 1.17 (> 0.3), and
    # the running (work t2) loses its over-all arousal >= 0, so it is aborted at once
    seen = types(log, "observation")[0]
    assert seen["t"] == 12.0 and seen["belief"] == pytest.approx(-0.77)
    broken = types(log, "plan_broken")
    assert [(e["action"], e["when"], e["t"]) for e in broken] == [("(work t2)", "over_all", 12.0)]
    aborted = types(log, "action_aborted")
    assert [(e["action"], e["t"], e["why"]) for e in aborted] == [
        ("(work t2)", 12.0, "(>= (arousal c1) 0)")]
    replans = types(log, "replan")
    assert [(r["reason"], r["t"]) for r in replans] == [("initial", 0.0), ("arousal_deviation", 12.0)]
    assert replans[1]["also"] == ["conditions"]
    after = [(e["t"], e["action"]) for e in types(log, "dispatch") if e["t"] >= 12.0]
    # two cheers lift c1 from -0.77 past 0 before any work; then t2 is redone, then t3
    assert [a for _, a in after] == ["(cheer c1)", "(cheer c1)", "(work t2)", "(work t3)"]
    assert after[0][0] == 12.0
    assert not any(e["action"] == "(work t2)" for e in types(log, "action_end") if e["t"] < 20)
    assert summary["completed"] and summary["completion_time"] == pytest.approx(52.003)


def test_one_unsure_utterance_does_not_flip_the_plan():
    sensor = ScriptedSensor("c1", [obs(5.0, "c1", -1.0, confidence=0.2)], end=6.0)
    loop, log, summary = run(ToyModel(), [sensor])
    assert summary["replan_count"] == 0
    belief = types(log, "observation")[0]["belief"]
    assert belief == pytest.approx(0.4 + 0.2 * (-1.4))


def test_deviation_threshold_triggers_a_replan_even_when_conditions_still_hold():
    sensor = ScriptedSensor("c2", [obs(5.0, "c2", 0.1, confidence=1.0)], end=6.0)
    loop, log, summary = run(ToyModel(), [sensor], threshold=0.3)
    assert summary["replans"].get("arousal_deviation") == 1
    error = types(log, "prediction_error")[0]
    assert error["child"] == "c2" and error["error"] == pytest.approx(0.7)


def test_injected_failure_replans_and_redoes_the_action():
    loop, log, summary = run(ToyModel(), failures=["work@15"])
    failed = types(log, "action_failed")
    assert len(failed) == 1 and failed[0]["action"] == "(work t2)" and failed[0]["t"] == 15.0
    assert summary["replans"]["action_failed"] == 1 and summary["failed"] == 1
    works = [e["action"] for e in types(log, "dispatch")]
    assert works.count("(work t2)") == 2
    assert summary["completed"] and summary["completion_time"] > 35.0


def test_no_plan_takes_a_safe_action_then_retries():
    model = ToyModel()
    model.unsolvable = 1
    loop, log, summary = run(model)
    no_plan = types(log, "no_plan")
    assert no_plan and no_plan[0]["then"] == "fallback" and no_plan[0]["why"] == "timeout"
    assert types(log, "dispatch")[0]["action"].startswith("(cheer")
    assert summary["replans"]["retry"] == 1 and summary["completed"]


def test_timeouts_back_off_even_with_a_safe_action_to_take():
    model = ToyModel()
    model.unsolvable = 3
    loop, log, summary = run(model, retry=20.0)
    retries = [e["retry_at"] for e in types(log, "no_plan")]
    assert retries == [20.0, 60.0, 140.0]  # 20, then 2x, then 4x: not one per cheer
    assert summary["completed"]


def test_a_proof_that_no_plan_exists_stops_the_loop():
    model = ToyModel()
    model.unsolvable = 1
    model.refusal = "unsolvable"
    loop, log, summary = run(model)
    (no_plan,) = types(log, "no_plan")
    assert no_plan["why"] == "unsolvable" and no_plan["then"] == "stop"
    (stopped,) = types(log, "stopped")
    assert "proved" in stopped["why"] and stopped["t"] == 0.0
    assert summary["unsolvable"] and not summary["completed"] and model.calls == 1
    assert not types(log, "dispatch") and "retry" not in summary["replans"]


def test_no_plan_and_no_safe_action_waits_and_retries():
    model = ToyModel()
    model.unsolvable = 2
    model.safe_steps = lambda state, now: []
    loop, log, summary = run(model, retry=4.0)
    waits = [e for e in types(log, "no_plan") if e["then"] == "wait"]
    assert len(waits) == 2 and waits[1]["t"] == 4.0 and waits[1]["retry_at"] == 12.0
    assert summary["replans"]["retry"] == 2 and summary["completed"]
    assert types(log, "dispatch")[0]["t"] == 12.0  # waited 4 s, then 8 s


def test_back_off_doubles_up_to_its_cap_and_resets_after_a_plan():
    from planner.loop.replan import Replanner

    model = ToyModel()
    model.unsolvable = 6
    model.safe_steps = lambda state, now: []
    replanner = Replanner(model, retry=4.0)  # cap: 8 x retry
    waits = []
    for now in (0.0, 10.0, 20.0, 30.0, 40.0, 50.0):
        result = replanner.replan(model.initial_state(), [], model.goal(), now)
        assert result.kind == "wait" and result.no_plan_reason == "timeout"
        waits.append(result.retry_at - now)
    assert waits == [4.0, 8.0, 16.0, 32.0, 32.0, 32.0]
    assert replanner.replan(model.initial_state(), [], model.goal(), 60.0).kind == "plan"
    model.unsolvable = 1
    again = replanner.replan(model.initial_state(), [], model.goal(), 70.0)
    assert again.retry_at == 74.0  # a plan in between: the next failure waits retry again


def test_the_loop_waits_out_the_capped_back_off():
    model = ToyModel()
    model.unsolvable = 5
    model.safe_steps = lambda state, now: []
    loop, log, summary = run(model, retry=1.0)
    waits = [e for e in types(log, "no_plan") if e["then"] == "wait"]
    # retry 1 s, then 2, 4, 8 and 8 (capped at 8 x): the first plan comes at 23 s
    assert [(e["t"], e["retry_at"]) for e in waits] == [
        (0.0, 1.0), (1.0, 3.0), (3.0, 7.0), (7.0, 15.0), (15.0, 23.0)]
    assert types(log, "dispatch")[0]["t"] == 23.0 and summary["completed"]


def test_goal_change_replans():
    model = ToyModel(toys=("t1", "t2", "t3", "t4"))
    log = EventLog()
    loop = Loop(model, SimClock(), log)
    loop.goal = frozenset({"t1", "t2"})
    loop.change_goal(frozenset({"t1", "t2", "t4"}), at=5.0)
    summary = loop.run()
    assert summary["replans"]["goal_changed"] == 1
    done = [e["action"] for e in types(log, "action_end")]
    assert "(work t4)" in done and "(work t3)" not in done


def test_stream_lost_keeps_the_last_estimate_and_decays_its_confidence():
    sensor = ScriptedSensor("c1", [obs(1.0, "c1", 0.3, 0.8), lost(2.0, "c1")], end=2.0)
    loop, log, summary = run(ToyModel(work=60.0), [sensor], half_life=20.0)
    assert types(log, "stream_lost")[0]["child"] == "c1"
    stale = types(log, "estimate_stale")  # after two half-lives
    assert stale and stale[0]["child"] == "c1" and stale[0]["t"] == pytest.approx(41.0)
    assert summary["children"]["c1"]["lost"] and summary["completed"]


def test_interrupt_keeps_the_log_complete_and_returns_a_summary(tmp_path):
    sensor = ScriptedSensor("c1", [obs(1.0, "c1", 0.5)], end=100.0)
    sensor.raise_at = 7.0
    path = tmp_path / "events.jsonl"
    loop, log, summary = run(ToyModel(), [sensor], path=path)
    events = read_events(path)
    assert [e["type"] for e in events][-2:] == ["interrupted", "summary"]
    assert summary["interrupted"] and not summary["completed"]
    assert any(e["type"] == "observation" for e in events)
    assert len(path.read_text().splitlines()) == len(events)


def test_a_stop_request_ends_the_loop_at_its_next_step():
    """The CLI's signal handler only sets a flag; the loop checks it between happenings."""
    sensor = ScriptedSensor("c1", [obs(1.0, "c1", 0.5)], end=100.0)
    log = EventLog()
    loop = Loop(ToyModel(), SimClock(), log, [sensor], LoopConfig(),
                should_stop=lambda: loop.now >= 5.0)
    summary = loop.run()
    assert summary["interrupted"] and not summary["completed"]
    assert [e["type"] for e in log.events][-2:] == ["interrupted", "summary"]
    assert 5.0 <= log.events[-1]["t"] < 6.0


def test_same_inputs_give_the_same_log_bytes(tmp_path):
    texts = []
    for name in ("a", "b"):
        sensor = ScriptedSensor("c1", [obs(3.0, "c1", -0.8), obs(4.0, "c1", -0.6)], end=9.0)
        run(ToyModel(), [sensor], failures=["work@25"], path=tmp_path / f"{name}.jsonl")
        texts.append((tmp_path / f"{name}.jsonl").read_bytes())
    assert texts[0] == texts[1] and len(texts[0]) > 500
    for line in texts[0].decode().splitlines():
        event = json.loads(line)
        assert "t" in event and "type" in event


def test_simulate_reports_the_first_broken_condition():
    model = ToyModel()
    state = model.initial_state()
    state.fluents[("arousal", "c2")] = -0.2
    steps = model.plan(model.initial_state(), [], model.goal(), 0.0)
    pred = simulate(model, state, [], steps, 0.0)
    assert pred.failure is not None and pred.failure.step.label == "(work t1)"
    assert pred.failure.condition == "(>= (arousal c2) 0)"
    ok = simulate(model, model.initial_state(), [], steps, 0.0)
    assert ok.failure is None and ok.at(("pleasure", "c1"), 100.0) == pytest.approx(0.35)


def test_failure_spec_parsing():
    spec = FailureSpec.parse("(Tidy kenny  toy1 box1 box1_wp)@240.5")
    assert spec.pattern == "(tidy kenny toy1 box1 box1_wp)" and spec.t == 240.5
    for bad in ("tidy", "@3", "tidy@soon", "tidy@-1"):
        with pytest.raises(ValueError):
            FailureSpec.parse(bad)


def test_observation_validation():
    with pytest.raises(ValueError):
        Observation(1.0, "c1", "arousal", 0.5, 1.5)
    with pytest.raises(ValueError):
        Observation(float("nan"), "c1", "arousal", 0.5, 0.5)
    assert Observation(1.0, "c1", "arousal", 0.5, 0.5).args == ("c1",)


class FakeTime:
    """Stands in for the ``time`` module: sleeping moves the clock, nothing else does."""

    def __init__(self):
        self.now = 1000.0
        self.slept = 0.0

    def monotonic(self):
        return self.now

    perf_counter = monotonic

    def process_time(self):
        return 0.0

    def sleep(self, seconds):
        assert seconds >= 0
        self.now += seconds
        self.slept += seconds


@pytest.fixture
def fake_time(monkeypatch):
    """Wall-clock behaviour without real time (real timing lives in bench/bench_loop.py)."""
    import planner.loop.clock
    import planner.loop.core
    import planner.loop.replan

    fake = FakeTime()
    for module in (planner.loop.clock, planner.loop.core, planner.loop.replan):
        monkeypatch.setattr(module, "time", fake)
    return fake


def test_wall_clock_paces_the_loop(fake_time):
    log = EventLog()
    loop = Loop(ToyModel(work=1.0), WallClock(speed=20.0), log)
    summary = loop.run()
    # three 1 s works, 1 ms apart, at 20x: the loop sleeps 3.002 / 20 s of wall time in all
    assert summary["completed"] and summary["completion_time"] == pytest.approx(3.002)
    assert fake_time.slept == pytest.approx(3.002 / 20)
    assert [e["t"] for e in types(log, "dispatch")] == pytest.approx([0.0, 1.001, 2.002])


def test_wall_clock_speed_must_be_positive():
    with pytest.raises(ValueError, match="speed above 0"):
        WallClock(speed=0.0)
    assert isinstance(make_clock(0), SimClock) and make_clock(2.0).speed == 2.0


# -- the paper's domain with the real planner (scripted observations, no audio) ----------

@pytest.fixture(scope="module")
def paper_model():
    from planner.loop.pddl_model import PddlModel
    from ser.hookup import SAFE_ACTIONS, default_files

    return PddlModel.from_files(*default_files(), safe_actions=SAFE_ACTIONS, time_limit=30.0)


def test_paper_problem_bored_child_gets_improve_boredom_before_the_task_goes_on(paper_model):
    sensor = ScriptedSensor("c1", [obs(20.0, "c1", -0.8, 0.3), obs(25.0, "c1", -0.8, 0.25),
                                   obs(32.0, "c1", -0.8, 0.22)], end=40.0)
    loop, log, summary = run(paper_model, [sensor])
    assert summary["completed"] and not types(log, "plan_unverified")
    bored = next(e["t"] for e in types(log, "observation") if e["belief"] < 0)
    replan = next(e for e in types(log, "replan") if e["t"] == bored)
    assert replan["reason"] == "conditions" and "arousal c1" in replan["condition"]
    later = [e["action"] for e in types(log, "dispatch") if e["t"] > bored]
    assert later[0].startswith("(improve-") and later[0].endswith(" c1)")
    # every task action started while all children's believed PAD were non-negative
    from planner.loop.timeline import series

    pad = series(log.events)
    tasks = [e for e in types(log, "dispatch") if e["action"].split()[0] in
             ("(move", "(classify", "(pickup", "(tidy", "(kid_give")]
    assert len(tasks) >= 10
    for e in tasks:
        for child, fluents in pad.items():
            for name, points in fluents.items():
                value = [v for t, v in points if t <= e["t"]][-1]
                assert value >= -1e-9, (e["action"], child, name, value)


def test_paper_problem_failed_pickup_is_replanned_to_completion(paper_model):
    loop, log, summary = run(paper_model, failures=["classify@30"])
    failed = types(log, "action_failed")
    assert failed and failed[0]["action"] == "(classify kenny toy1 toy1_wp)"
    assert summary["completed"] and summary["replans"]["action_failed"] == 1
    ends = [e["action"] for e in types(log, "action_end")]
    assert "(classify kenny toy1 toy1_wp)" in ends  # redone after the failure


def test_paper_model_explains_failed_conditions_and_offers_safe_actions(paper_model):
    state = paper_model.initial_state()
    state.fluents[("arousal", "c1")] = -0.2
    move = Step(0.0, "move", ("kenny", "kenny_wp", "toy1_wp"), 10.0)
    assert paper_model.check(state, move, START) == "(>= (arousal c1) 0) [arousal c1 = -0.2]"
    safe = paper_model.safe_steps(state, 5.0)
    assert safe[0].label == "(improve-boredom c1)" and safe[0].start == 5.0
    state.atoms.discard(("not_busy",))
    assert paper_model.safe_steps(state, 5.0) == []


def test_observation_file_replays_another_sensor(tmp_path):
    from planner.loop import ObservationFile

    path = tmp_path / "face_c1.jsonl"
    path.write_text('{"t": 12.0, "fluent": "arousal", "value": -0.9, "confidence": 0.9}\n\n'
                    '{"t": 13.0, "child": "c1", "fluent": "arousal", "value": -0.9, '
                    '"confidence": 0.9, "source": "face"}\n')
    loop, log, summary = run(ToyModel(), [ObservationFile("c1", str(path))])
    seen = types(log, "observation")
    assert [e["t"] for e in seen] == [12.0, 13.0] and seen[1]["source"] == "face"
    assert any(e["action"] == "(cheer c1)" for e in types(log, "dispatch"))
    assert types(log, "stream_lost")[0]["why"] == "observation file ended"
    for text, message in [('{"t": 1, "value": 0.1}', "missing 'fluent'"),
                          ('{"t": 1, "fluent": "arousal", "value": 0.1, "confidence": 3}',
                           "confidence must lie"),
                          ('{"t": 1, "child": "c2", "fluent": "arousal", "value": 0.1}',
                           "not 'c1'"),
                          ("[1, 2]", "expected a JSON object"), ("{oops", "")]:
        path.write_text(text + "\n")
        with pytest.raises(ValueError, match=f"face_c1.jsonl:1: .*{message}"):
            ObservationFile("c1", str(path))


def test_failure_of_an_action_that_starts_after_the_given_time():
    sensor = ScriptedSensor("c1", [obs(2.0, "c1", -0.9, 1.0)], end=3.0)
    loop, log, summary = run(ToyModel(), [sensor], failures=["cheer@1"])
    failed = types(log, "action_failed")
    # work t1 is aborted at 2 s (its invariant broke), the first cheer starts then and fails
    assert len(failed) == 1 and failed[0]["action"] == "(cheer c1)" and failed[0]["t"] == 2.0
    assert types(log, "dispatch")[1]["action"] == "(cheer c1)"
    assert summary["completed"] and summary["replans"]["action_failed"] == 1
    assert [e["action"] for e in types(log, "action_end")].count("(cheer c1)") >= 1


def test_on_a_wall_clock_a_new_plan_starts_after_the_planner_thought(fake_time):
    class SlowToy(ToyModel):
        def plan(self, state, running, goal, now):
            fake_time.sleep(0.1)  # the planner thinks for 0.1 s of wall time
            return super().plan(state, running, goal, now)

    log = EventLog()
    summary = Loop(SlowToy(work=1.0), WallClock(speed=20.0), log).run()
    replan = types(log, "replan")[0]
    first = types(log, "dispatch")[0]
    # 0.1 s of thought at 20x is 2 loop seconds: the plan's first step starts then, not at 0
    assert replan["latency"] == pytest.approx(2.0)
    assert first["t"] == pytest.approx(2.0) and first["start"] == pytest.approx(2.0)
    assert summary["completion_time"] == pytest.approx(2.0 + 3.002)


def test_the_pddl_model_explains_compound_conditions(tmp_path):
    from planner.loop.pddl_model import PddlModel

    domain, problem = tmp_path / "m.pddl", tmp_path / "p.pddl"
    domain.write_text("""(define (domain m) (:requirements :durative-actions :fluents)
     (:predicates (ok)) (:functions (p) (q))
     (:durative-action go :parameters () :duration (= ?duration 2)
      :condition (and (at start (>= (+ (p) (* 2 (q))) 1.5)) (over all (> (- (p) (q)) (- 1)))
                      (at end (< (/ (p) ?duration) 3)))
      :effect (at end (ok)))
     (:action bump :parameters () :precondition (ok)
      :effect (and (increase (p) 1) (increase (q) 1))))""")
    problem.write_text("(define (problem x) (:domain m) (:init (= (p) 0.2) (= (q) 0.1)) (:goal (ok)))")
    model = PddlModel.from_files(str(domain), str(problem))
    state, go = model.initial_state(), Step(0.0, "go", (), 2.0)
    assert model.check(state, go, START) == "(>= (+ (p) (* 2 (q))) 1.5) [p = 0.2, q = 0.1]"
    state.fluents[("p",)] = 20.0
    assert model.check(state, go, START) is None
    assert model.check(state, go, END) == "(< (/ (p) 2) 3) [p = 20]"
    state.fluents[("q",)] = 30.0
    assert model.check(state, go, OVER_ALL) == "(> (- (p) (q)) -1) [p = 20, q = 30]"


def test_summary_counts_and_event_fields():
    sensor = ScriptedSensor("c1", [obs(1.0, "c1", 0.3, 0.8), lost(2.0, "c1"),
                                   Observation(3.0, "c1", "smile", 0.5, 0.5)], end=3.0)
    loop, log, summary = run(ToyModel(work=60.0), [sensor], half_life=20.0)
    assert summary["dispatched"] == 3 == len(types(log, "dispatch"))
    stale = types(log, "estimate_stale")[0]
    assert (stale["child"], stale["fluent"]) == ("c1", "arousal")
    ignored = types(log, "observation_ignored")
    assert [(e["t"], e["fluent"], e["value"], e["why"]) for e in ignored] == [
        (3.0, "smile", 0.5, "the model has no such fluent")]


def test_half_heard_utterances_are_logged_with_their_value_but_not_acted_on():
    class Closing(ScriptedSensor):
        def close(self, t):
            return [obs(t, "c1", -0.5, 0.4)]

    sensor = Closing("c1", [obs(1.0, "c1", 0.5)], end=100.0)
    log = EventLog()
    loop = Loop(ToyModel(), SimClock(), log, [sensor], LoopConfig(),
                should_stop=lambda: loop.now >= 5.0)
    loop.run()
    last = [e for e in types(log, "observation") if e.get("acted_on") is False]
    assert len(last) == 1 and last[0]["value"] == -0.5 and last[0]["confidence"] == 0.4
    assert last[0]["fluent"] == "arousal" and last[0]["child"] == "c1"


def test_replanner_reports_the_cpu_time_of_the_planner_call(monkeypatch):
    import planner.loop.replan as R

    class Clock:
        cpu = [100.0, 100.25]

        def perf_counter(self):
            return 7.0

        def process_time(self):
            return self.cpu.pop(0)

    monkeypatch.setattr(R, "time", Clock())
    replanner = R.Replanner(ToyModel())
    model = replanner.model
    assert replanner.replan(model.initial_state(), [], model.goal(), 0.0).kind == "plan"
    assert replanner.last_cpu == pytest.approx(0.25)


def test_continuous_variant_runs_in_the_loop_and_ends_before_the_session(tmp_path):
    """The generator's continuous PAD variant through the loop: a failed action is
    replanned, the plan's steps all end before the timed literal that closes the session."""
    from planner.domains.squirrel_emotion import generate as gen
    from planner.loop.pddl_model import PddlModel
    from ser.hookup import SAFE_ACTIONS

    domain, problem = gen.generate(3, 3, 1, seed=1, continuous=True)
    (tmp_path / "d.pddl").write_text(domain)
    (tmp_path / "p.pddl").write_text(problem)
    model = PddlModel.from_files(tmp_path / "d.pddl", tmp_path / "p.pddl", safe_actions=SAFE_ACTIONS,
                                 time_limit=10.0)
    assert [t for t, _ in model.task.tils] == [gen.SESSION_PER_TOY * 3]
    loop, log, summary = run(model, failures=["classify@30"])
    assert summary["completed"] and summary["replans"]["action_failed"] == 1
    assert summary["completion_time"] < gen.SESSION_PER_TOY * 3
    # continuous change is believed at each action's end: pleasure fell during the first move
    first_end = types(log, "action_end")[0]
    assert first_end["changed"] and any(k.startswith("pleasure") for k in first_end["changed"])


def test_a_log_on_the_callers_stream_leaves_it_open():
    import io

    stream = io.StringIO()
    log = EventLog(stream=stream)
    log.emit(1.0, "note", text="hi")
    log.close()
    assert not stream.closed and json.loads(stream.getvalue())["type"] == "note"


def test_the_pddl_model_reports_a_proof_of_no_plan_as_unsolvable(tmp_path):
    from planner.loop.pddl_model import PddlModel

    domain, problem = tmp_path / "d.pddl", tmp_path / "p.pddl"
    domain.write_text("""(define (domain lamp) (:predicates (lit) (wired))
     (:action light :parameters () :precondition (wired) :effect (lit)))""")
    problem.write_text("(define (problem p) (:domain lamp) (:init) (:goal (lit)))")
    model = PddlModel.from_files(str(domain), str(problem))
    with pytest.raises(NoPlan) as e:
        model.plan(model.initial_state(), [], model.goal(), 0.0)
    assert e.value.reason == "unsolvable" and str(e.value).startswith("unsolvable: ")
    assert len(str(e.value)) > len("unsolvable: ")  # the planner's own words follow


# -- pinned by the mutation run (bench/mutation.py) -------------------------------------

class Broken(ToyModel):
    """Every plan starts with work on a toy that is not there: blocked at once, every time."""

    def plan(self, state, running, goal, now):
        self.calls += 1
        return [Step(now, "work", ("gone",), 10.0)]


def test_replans_at_one_instant_are_capped_then_the_loop_waits_and_stops_at_max_time():
    loop, log, summary = run(Broken(), max_time=25.0, retry=10.0, max_replans_per_instant=3)
    by_instant = {}
    for e in types(log, "replan"):
        by_instant[e["t"]] = by_instant.get(e["t"], 0) + 1
    assert by_instant == {0.0: 3, 10.0: 3, 20.0: 3}  # the 4th at each instant is refused
    storms = types(log, "replan_storm")
    assert [(e["t"], e["why"]) for e in storms] == [
        (t, "4 replans at one instant; waiting") for t in (0.0, 10.0, 20.0)]
    (stopped,) = types(log, "stopped")
    assert stopped["why"] == "max_time reached" and stopped["t"] == 20.0
    assert not summary["completed"] and summary["dispatched"] == 0


def test_a_loop_with_nothing_left_to_do_says_so():
    model = ToyModel()
    model.goal_reached = lambda state, goal: False  # the plan runs out without the goal
    loop, log, summary = run(model, max_time=1000.0)
    (stopped,) = types(log, "stopped")
    assert stopped["why"] == "nothing left to do" and not summary["completed"]


class Lamp:
    """Actions that may overlap: ``hold`` needs (lamp) over all; ``switch`` turns it off at
    its end; ``seal`` needs (lamp) at its end. No fluents, no children."""

    def check(self, state, step, when):
        need = {("hold", OVER_ALL), ("seal", END)}
        if (step.name, when) in need and ("lamp",) not in state.atoms:
            return "(lamp)"
        return None

    def apply(self, state, step, when):
        if step.name == "switch" and when == END:
            state.atoms.discard(("lamp",))
        if step.name == "seal" and when == START:
            state.atoms.add(("sealing",))


def lamp_state():
    return WorldState({("lamp",)}, {})


def test_simulate_finds_an_over_all_condition_broken_by_another_action_end():
    hold, switch = Step(0.0, "hold", (), 10.0), Step(1.0, "switch", (), 2.0)
    pred = simulate(Lamp(), lamp_state(), [hold], [switch], 0.5)
    f = pred.failure
    assert (f.t, f.step, f.when, f.condition, f.running) == (3.0, hold, OVER_ALL, "(lamp)", True)
    later = simulate(Lamp(), lamp_state(), [], [Step(0.0, "hold", (), 10.0), switch], 0.0)
    assert later.failure.running is False and later.failure.t == 3.0
    fine = simulate(Lamp(), lamp_state(), [], [Step(0.0, "hold", (), 1.0), switch], 0.0)
    assert fine.failure is None and fine.times == [0.0, 0.0, 1.0, 1.0, 3.0]


def test_an_end_condition_that_fails_blocks_the_action_at_its_end_and_undoes_its_start():
    from planner.loop.dispatch import Dispatcher

    state = lamp_state()
    d = Dispatcher(Lamp())
    seal, switch = Step(0.0, "seal", (), 5.0), Step(0.0, "switch", (), 2.0)
    d.install([seal, switch])
    assert [(o.kind, o.t, o.step) for o in (d.execute(state), d.execute(state))] == [
        ("dispatch", 0.0, seal), ("dispatch", 0.0, switch)]
    assert ("sealing",) in state.atoms
    assert (d.execute(state).kind, ("lamp",) in state.atoms) == ("end", False)
    out = d.execute(state)
    assert (out.kind, out.t, out.step, out.condition) == ("blocked", 5.0, seal, "(lamp)")
    assert ("sealing",) not in state.atoms and d.idle


def test_actions_ending_together_end_in_the_order_they_started():
    from planner.loop.dispatch import Dispatcher

    state = lamp_state()
    d = Dispatcher(Lamp())
    steps = [Step(0.0, "hold", ("a",), 4.0), Step(1.0, "hold", ("b",), 3.0),
             Step(2.0, "hold", ("c",), 2.0)]
    d.install(steps)
    order = [(o.kind, o.t, o.step.args[0]) for o in (d.execute(state) for _ in range(6))]
    assert order == [("dispatch", 0.0, "a"), ("dispatch", 1.0, "b"), ("dispatch", 2.0, "c"),
                     ("end", 4.0, "a"), ("end", 4.0, "b"), ("end", 4.0, "c")]


SHOP = """(define (domain shop) (:requirements :durative-actions :timed-initial-literals)
  (:predicates (open) (bought))
  (:durative-action buy :parameters () :duration (= ?duration 2)
    :condition (at start (open)) :effect (at end (bought))))"""


def test_the_pddl_model_applies_timed_literals_due_by_a_step(tmp_path):
    from planner.loop.pddl_model import PddlModel

    (tmp_path / "d.pddl").write_text(SHOP)
    (tmp_path / "p.pddl").write_text(
        "(define (problem p) (:domain shop) (:init (at 5 (open)) (at 9 (not (open))))"
        " (:goal (bought)))")
    model = PddlModel.from_files(tmp_path / "d.pddl", tmp_path / "p.pddl")
    early = model.initial_state()
    assert model.check(early, Step(1.0, "buy", (), 2.0), START) == "(open)"
    assert early.timed_done == 0
    state = model.initial_state()
    assert model.check(state, Step(6.0, "buy", (), 2.0), START) is None
    assert state.timed_done == 1 and ("open",) in state.atoms
    model.apply(state, Step(9.5, "buy", (), 0.0), START)  # past the second literal too
    assert state.timed_done == 2 and ("open",) not in state.atoms


def test_safe_steps_for_children_equally_off_are_ordered_by_label(paper_model):
    state = paper_model.initial_state()
    for c in ("c1", "c2"):
        for name in ("pleasure", "arousal", "dominance"):
            if (name, c) in state.fluents:
                state.fluents[(name, c)] = -0.1
    # c1 and c2 tie on P + A + D (-0.3 each) and on the action: the label breaks the tie
    labels = [s.label for s in paper_model.safe_steps(state, 0.0)]
    assert labels == ["(improve-boredom c1)", "(improve-boredom c2)", "(maintain-happiness c3)"]


def test_the_timeline_rebuilds_actions_and_pad_series_from_a_log():
    from planner.loop.timeline import actions, series

    loop, log, summary = run(ToyModel(), failures=["work@15"])
    spans = actions(log.events)
    assert [(a, s, e, o) for a, s, e, o in spans][:3] == [
        ("(work t1)", 0.0, 10.0, "done"), ("(work t2)", 10.001, 15.0, "failed"),
        ("(work t2)", 15.0, 25.0, "done")]
    assert spans[-1][3] == "done" and spans[-1][2] == log.events[-1]["t"]
    events = [{"t": 0.0, "type": "start", "fluents": {"arousal c1": 0.4, "pleasure c1": 0.5}},
              {"t": 2.0, "type": "dispatch", "action": "(cheer c1)"},
              {"t": 5.0, "type": "observation", "fluent": "arousal", "child": "c1", "belief": -0.2},
              {"t": 7.0, "type": "action_end", "action": "(cheer c1)", "changed": {"arousal c1": 0.3}},
              {"t": 9.0, "type": "dispatch", "action": "(work t1)"}]
    assert series(events) == {"c1": {"arousal": [(0.0, 0.4), (5.0, -0.2), (7.0, 0.3), (9.0, 0.3)],
                                     "pleasure": [(0.0, 0.5), (9.0, 0.5)]}}
    assert actions(events) == [("(cheer c1)", 2.0, 7.0, "done"), ("(work t1)", 9.0, 9.0, "running")]


def test_observations_are_counted_per_child_and_logged_to_the_microsecond():
    sensor = ScriptedSensor("c1", [obs(1.0, "c1", 0.4 + 1e-7), obs(2.0, "c1", 0.4),
                                   obs(3.0, "c1", 0.4)], end=4.0)
    loop, log, summary = run(ToyModel(), [sensor])
    assert summary["children"]["c1"]["observations"] == 3
    assert types(log, "observation")[0]["value"] == 0.4  # rounded to 6 decimals


def test_a_plan_step_before_now_is_moved_to_now():
    from planner.loop.replan import Replanner

    model = ToyModel()
    model.plan = lambda state, running, goal, now: [Step(now - 3.0, "work", ("t1",), 10.0),
                                                    Step(now + 2.0, "work", ("t2",), 10.0)]
    result = Replanner(model).replan(model.initial_state(), [], model.goal(), 20.0)
    assert [(s.start, s.end) for s in result.steps] == [(20.0, 30.0), (22.0, 32.0)]


def test_an_observation_file_keeps_its_child(tmp_path):
    from planner.loop import ObservationFile

    path = tmp_path / "c2.jsonl"
    path.write_text('{"t": 1.0, "fluent": "arousal", "value": 0.2}\n')
    sensor = ObservationFile("c2", str(path))
    assert sensor.child == "c2" and [o.child for o in sensor.items] == ["c2"]


def test_safe_steps_judge_conditions_on_the_duration_and_the_over_all_after_the_start(
        paper_model, tmp_path):
    from planner.loop.pddl_model import PddlModel

    # a distressed c1: improve-distress's over-all (> (arousal c1) 0) holds after its start
    state = paper_model.initial_state()
    state.fluents.update({("pleasure", "c1"): 0.3, ("arousal", "c1"): 0.8, ("dominance", "c1"): 0.6})
    labels = [s.label for s in paper_model.safe_steps(state, 0.0)]
    assert "(improve-distress c1)" in labels and "(accommodate-distress c1)" in labels
    # a safe action whose start condition reads ?duration: judged at the duration it would take
    (tmp_path / "d.pddl").write_text("""(define (domain drive)
     (:requirements :fluents :durative-actions :duration-inequalities)
     (:predicates (there)) (:functions (battery))
     (:durative-action drive :parameters () :duration (<= ?duration 10)
      :condition (at start (>= (battery) (* 2 ?duration)))
      :effect (and (at end (there)) (at end (decrease (battery) (* 2 ?duration))))))""")
    for battery, offered in ((6.0, [("(drive)", 2.0)]), (3.0, [])):
        (tmp_path / "p.pddl").write_text("(define (problem p) (:domain drive)"
                                         f" (:init (= (battery) {battery})) (:goal (there)))")
        model = PddlModel.from_files(tmp_path / "d.pddl", tmp_path / "p.pddl",
                                     safe_actions=("drive",), safe_duration=2.0)
        got = model.safe_steps(model.initial_state(), 1.0)
        assert [(s.label, s.duration) for s in got] == offered


def test_a_sensors_note_is_logged_at_its_own_time_and_changes_nothing():
    from planner.loop import SensorNote

    note = SensorNote(2.5, "c1", "crosstalk", {"mic": "c1", "owner": "c2", "share": 0.75})
    sensor = ScriptedSensor("c1", [note], end=3.0)
    loop, log, summary = run(ToyModel(), [sensor])
    assert types(log, "crosstalk") == [
        {"t": 2.5, "type": "crosstalk", "child": "c1", "mic": "c1", "owner": "c2", "share": 0.75}]
    assert summary["replans"] == {"initial": 1} and summary["completed"]


@pytest.mark.parametrize("timing", [False, True])
def test_compute_times_are_logged_only_when_asked_for(timing):
    # the planner's compute time differs run to run: only a timing log carries it
    log = EventLog(timing=timing)
    summary = Loop(ToyModel(), SimClock(), log).run()
    replans = types(log, "replan")
    assert replans and all(("compute_ms" in e) == timing for e in replans)
    assert summary["completed"]
