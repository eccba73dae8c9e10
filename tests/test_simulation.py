"""Decentralization, determinism and solver-failure handling of the simulation."""

import json

import numpy as np
import pytest

from nbo_casadi import simulation
from nbo_casadi.nbo import SolveResult
from nbo_casadi.policies import make_planner
from nbo_casadi.results import to_jsonable, without_timings
from nbo_casadi.simulation import advance, plan_all, run, sense_and_track, start, views


def plan_signature(decision):
    return (decision.control.tolist(), decision.message, decision.plan.cost, decision.plan.sequence)


def test_plan_unchanged_when_other_agents_tracks_are_garbage(tiny):
    state = start(tiny)
    for _ in range(2):
        advance(state)  # messages flow, tracks differ between agents
    sense_and_track(state)
    before = [plan_signature(state.planner.plan(v)) for v in views(state)]
    for victim in state.agents:
        for other in state.agents:
            if other is victim:
                continue
            for rec in other.tracker._records:  # overwrite every stored track with NaN
                for arr in (rec.x_prior, rec.P_prior, rec.x_post, rec.P_post):
                    arr[...] = np.nan
        view = views(state)[victim.index]
        assert np.all(np.isfinite(view.track_means))
        assert plan_signature(state.planner.plan(view)) == before[victim.index]
        break  # the first agent's check corrupted everyone else; the others follow below
    # and the other way round: corrupt agent 0, agent 1 must still plan as before
    state2 = start(tiny)
    for _ in range(2):
        advance(state2)
    sense_and_track(state2)
    ref = plan_signature(state2.planner.plan(views(state2)[1]))
    for rec in state2.agents[0].tracker._records:
        rec.x_post[...] = np.nan
        rec.P_post[...] = np.nan
    assert plan_signature(state2.planner.plan(views(state2)[1])) == ref


# what a planner may read (docs/model.md, 8): its own tracks and memory, the UAV states and
# history, the free safety broadcast (sides, disks, autopilot, loiter programs), its own
# beta, and with planner.coordination shared the others' broadcast plans; nothing of another
# agent's tracker
VIEW_FIELDS = {
    "agent",
    "step",
    "uav_states",
    "uav_history",
    "track_means",
    "track_covs",
    "track_history",
    "previous_plan",
    "backup_sides",
    "beta",
    "backup_disks",
    "autopilot",
    "plans",
    "backup_programs",
}


def test_an_agent_view_holds_only_what_the_agent_may_read():
    import dataclasses

    from nbo_casadi.policies import AgentView

    assert {f.name for f in dataclasses.fields(AgentView)} == VIEW_FIELDS


def test_a_shared_plan_is_unchanged_when_other_agents_tracks_are_garbage(tiny):
    from nbo_casadi.scenario import replace

    sc = replace(tiny, **{"planner.coordination": "shared"})
    state = start(sc)
    for _ in range(2):
        advance(state)  # messages flow, plans are broadcast
    sense_and_track(state)
    assert all(p is not None for p in state.world.plans)
    ref = plan_signature(state.planner.plan(views(state)[1]))
    for rec in state.agents[0].tracker._records:
        for arr in (rec.x_prior, rec.P_prior, rec.x_post, rec.P_post):
            arr[...] = np.nan
    state.agents[0].previous_plan = None  # its memory too: only its broadcast plan crosses
    assert plan_signature(state.planner.plan(views(state)[1])) == ref


def test_agents_only_share_what_was_sent(tiny):
    state = start(tiny)
    rec = advance(state)
    delivered = {(m["sender"], m["receiver"]) for m in rec["messages"] if m["delivered"]}
    sense_and_track(state)
    for a in state.agents:
        senders = {o.sensor for r in a.tracker._records for o in r.observations} - {a.index}
        assert senders == {s for s, r in delivered if r == a.index}


def test_same_seed_same_results_other_seed_differs(tiny):
    a = without_timings(to_jsonable(run(tiny, seed=4).to_dict()))
    b = without_timings(to_jsonable(run(tiny, seed=4).to_dict()))
    c = without_timings(to_jsonable(run(tiny, seed=5).to_dict()))
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert a["steps"][0]["targets"] == c["steps"][0]["targets"]  # same initial truth ...
    assert a["steps"][0]["tracks"] != c["steps"][0]["tracks"]  # ... different noise


def test_metrics_match_the_log(tiny):
    result = run(tiny, seed=2)
    errs = []
    for step in result.steps:
        truth = np.array(step["targets"])[:, :2]
        est = np.array([t["means"] for t in step["tracks"]])[:, :, :2]
        errs.append(np.mean(np.sum((est - truth) ** 2, axis=-1)))
    assert result.metrics["avg_location_error"] == pytest.approx(np.mean(errs), rel=1e-12)
    costs = [sum(m["path_cost"] for m in s["messages"]) for s in result.steps]
    assert result.metrics["avg_comm_cost"] == pytest.approx(np.mean(costs), rel=1e-12)
    for step in result.steps:
        pos = np.array(step["uavs"])[:, :2]
        for m in step["messages"]:  # alpha * distance for the two-UAV direct link
            d = np.linalg.norm(pos[m["sender"]] - pos[m["receiver"]])
            assert m["path_cost"] == pytest.approx(tiny.alpha * d, rel=1e-12)


def test_solver_failure_falls_back_and_is_recorded(tiny, monkeypatch):
    planner = make_planner(tiny)
    state = start(tiny, planner=planner)
    advance(state)  # step 0 solves normally: there is a previous plan to fall back on
    from nbo_casadi.nbo import NBOProblem

    def failing_solve(self, p, x0, warm=None):
        return SolveResult(
            np.full_like(x0, np.nan), float("nan"), "Infeasible_Problem_Detected", False, 3, 0.0
        )

    monkeypatch.setattr(NBOProblem, "solve", failing_solve)
    previous = [a.previous_plan.copy() for a in state.agents]
    rec = advance(state)
    for a, d in zip(state.agents, rec["decisions"], strict=True):
        assert d["fallback"] == "shifted previous plan"
        assert d["n_failed"] == d["n_candidates"] > 0
        assert "all solves failed" in d["status"]
        # the applied control is step 1 of the previous plan (the shifted plan's step 0)
        prev_controls = planner_controls(state, previous[a.index])
        np.testing.assert_allclose(d["control"], prev_controls[a.index, 1])
    assert rec["messages"] == []
    monkeypatch.undo()
    result_metrics = simulation.summarize(state.log)
    assert result_metrics["fallbacks"] == 2 and result_metrics["solver_failures"] > 0


def planner_controls(state, x):
    from nbo_casadi.nbo import ProblemStructure, build_problem

    s = state.scenario
    problem = build_problem(s, ProblemStructure(s.n_uavs, s.n_targets, s.horizon, s.history))
    return problem.controls(x)


def test_level_flight_when_the_very_first_solve_fails(tiny, monkeypatch):
    from nbo_casadi.nbo import NBOProblem

    monkeypatch.setattr(
        NBOProblem,
        "solve",
        lambda self, p, x0, warm=None: SolveResult(x0, float("nan"), "error: NaN", False, -1, 0.0),
    )
    result = run(tiny)
    assert result.metrics["fallbacks"] == 2 * tiny.steps
    first = result.steps[0]["decisions"][0]
    assert first["fallback"] == "level flight" and first["control"] == [0.0, 0.0]


def test_a_crash_mid_run_keeps_the_completed_steps(tiny, crash_at_step):
    crash_at_step(3)
    with pytest.raises(simulation.SimulationError) as info:
        run(tiny)
    assert len(info.value.partial.steps) == 2
    assert "injected" in info.value.partial.error


def test_plan_all_plans_every_agent(tiny):
    state = start(tiny)
    sense_and_track(state)
    decisions = plan_all(state)
    assert len(decisions) == tiny.n_uavs
    assert all(d.plan.success for d in decisions)
