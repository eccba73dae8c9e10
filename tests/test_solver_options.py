"""Solver options that are only speed-ups reach the reference path's optimum and leave the
closed loop as it is.

The reference path is every comm candidate solved from the warm-start plan. With
``solver.warm_start`` each candidate after the first starts from a solved neighbour's
primal-dual point instead: the same local optimum, in fewer IPOPT iterations. With
``solver.acceptable_iter`` IPOPT stops once that many iterates in a row are within
acceptable_tol: the same optimum as running on to tol, in fewer iterations. (The other
options have their own tests: nested against lifted and exact against limited-memory
Hessians in test_nbo.py, compiled against uncompiled in test_compile.py.)
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from nbo_casadi import nbo
from nbo_casadi.comm import CommParams, comm_sequences, encode_comm
from nbo_casadi.nbo import ProblemStructure, build_problem
from nbo_casadi.policies import view_inputs
from nbo_casadi.scenario import load_scenario, replace
from nbo_casadi.search import AgentFrame
from nbo_casadi.simulation import advance, run, start, views

from .conftest import SCENARIOS


def _shipped(**overrides):
    """two_uav as shipped (25 m separation, fast search), H = 3, L = 1."""
    base = {"planner.horizon": 3, "planner.history": 1, "steps": 4}
    return load_scenario(SCENARIOS / "two_uav.yaml", {**base, **overrides})


def _frame_cases(scenario, step_views):
    """(problem, every candidate's params, x_guess) in the agent frame, per view."""
    out = []
    for view in step_views:
        st = ProblemStructure(scenario.n_uavs, scenario.n_targets, scenario.horizon, 1)
        problem = build_problem(scenario, st)
        inputs = view_inputs(view, scenario.beta, booked_share=scenario.booked_share)
        frame = AgentFrame(problem, inputs, view.agent)
        fp, fin = frame.problem, frame.inputs
        x_guess = frame.x_to_frame(problem.initial_guess(view.uav_states, view.previous_plan))
        positions = fp.positions(x_guess, fp.pack_params(fin, CommParams.none(fp.structure)))
        params = [
            fp.pack_params(fin, encode_comm(fp.structure, 0, seq, positions, scenario.comm_range))
            for seq in comm_sequences(0, fp.structure, view.step)
        ]
        out.append((fp, params, x_guess))
    return out


@pytest.mark.parametrize("separation", [25.0, 0.0])
def test_a_warm_started_candidate_reaches_the_reference_optimum(separation):
    """Every candidate of a decision, started from the first candidate's solution, reaches
    the objective of its solve from the warm-start plan, in fewer iterations in total."""
    sc = _shipped(**{"uav.min_separation": separation, "planner.beta": 50.0})
    state = start(sc)
    advance(state)
    advance(state)
    cases = _frame_cases(sc, views(state))
    cold_iterations = warm_iterations = compared = 0
    for problem, params, x_guess in cases:
        assert problem.warm_solver is not None
        first = problem.solve(params[0], x_guess)
        assert first.success and first.start is not None
        for p in params[1:]:
            cold = problem.solve(p, x_guess)
            warm = problem.solve(p, x_guess, first.start)
            assert cold.success and warm.success
            assert warm.objective == pytest.approx(cold.objective, rel=1e-6)
            np.testing.assert_allclose(
                problem.controls(warm.x)[:, :-1], problem.controls(cold.x)[:, :-1], atol=1e-4
            )
            cold_iterations += cold.iterations
            warm_iterations += warm.iterations
            compared += 1
    assert compared >= 2 * 26  # both agents, every other sequence (27 at H = 3, L = 1)
    assert warm_iterations < 0.8 * cold_iterations


def test_warm_starts_leave_the_closed_loop_unchanged():
    """The same short run (shipped separation, fast search) with and without warm starts:
    the same messages and controls at every step."""

    def decisions(warm: bool):
        result = run(_shipped(**{"solver.warm_start": warm}))
        return [[d for d in step["decisions"]] for step in result.steps]

    on, off = decisions(True), decisions(False)
    assert len(on) == len(off) == 4
    for step_on, step_off in zip(on, off, strict=True):
        for a, b in zip(step_on, step_off, strict=True):
            assert a["sequence"] == b["sequence"] and a["message"] == b["message"]
            np.testing.assert_allclose(a["control"], b["control"], atol=1e-5)
            assert a["cost"] == pytest.approx(b["cost"], rel=1e-6)


def test_stopping_at_acceptable_iterates_reaches_the_reference_optimum():
    """With ``solver.acceptable_iter`` 2 (the shipped stop: two iterates in a row within
    acceptable_tol) every warm-started candidate of a three-UAV decision reaches the
    objective and controls of the solve that runs on to tol (IPOPT's default of 15 such
    iterates), in no more iterations, and in fewer on some (the slow tails it cuts come from
    warm starts with their small barrier parameter, at a high beta)."""
    sc = load_scenario(
        SCENARIOS / "three_uav.yaml",
        {"planner.beta": 50.0, "planner.horizon": 3, "planner.history": 1, "steps": 4},
    )
    state = start(sc)
    advance(state)
    advance(state)
    cases = {
        n: _frame_cases(replace(sc, **{"solver.acceptable_iter": n}), views(state)) for n in (2, 15)
    }
    fewer = compared = 0
    for (early, params, x_guess), (full, _, _) in zip(cases[2], cases[15], strict=True):
        first = full.solve(params[0], x_guess)
        assert first.success
        for p in params[1:]:
            a, b = early.solve(p, x_guess, first.start), full.solve(p, x_guess, first.start)
            assert a.success and b.success
            assert a.objective == pytest.approx(b.objective, rel=1e-6)
            # controls within 1e-3 (0.06 deg of bank): the stop leaves the last 1e-4 of
            # the KKT error, along directions in which the objective is flat to 1e-6
            np.testing.assert_allclose(
                early.controls(a.x)[:, :-1], full.controls(b.x)[:, :-1], atol=1e-3
            )
            assert a.iterations <= b.iterations
            fewer += a.iterations < b.iterations
            compared += 1
    assert compared == 3 * 124  # every agent, every sequence but the first (5^3 at H = 3)
    assert fewer > 0  # the option takes effect


def test_stopping_at_acceptable_iterates_leaves_the_closed_loop_unchanged():
    """The same short run with ``solver.acceptable_iter`` 2 and 15: the same messages and
    controls at every step."""

    def decisions(n: int):
        result = run(_shipped(**{"solver.acceptable_iter": n, "planner.beta": 50.0}))
        return [[d for d in step["decisions"]] for step in result.steps]

    early, full = decisions(2), decisions(15)
    assert len(early) == len(full) == 4
    for step_a, step_b in zip(early, full, strict=True):
        for a, b in zip(step_a, step_b, strict=True):
            assert a["sequence"] == b["sequence"] and a["message"] == b["message"]
            np.testing.assert_allclose(a["control"], b["control"], atol=1e-5)
            assert a["cost"] == pytest.approx(b["cost"], rel=1e-6)


def test_warm_start_off_solves_every_candidate_from_the_plan():
    sc = _shipped(**{"solver.warm_start": False})
    problem = build_problem(sc, ProblemStructure(2, 2, 3, 1, own_sensor_only=True))
    assert problem.warm_solver is None
    sc_on = replace(sc, **{"solver.warm_start": True})
    assert build_problem(sc_on, ProblemStructure(2, 2, 3, 1, own_sensor_only=True)).warm_solver


def test_a_build_puts_the_solver_on_one_thread_unless_the_user_chose(monkeypatch, two_uav):
    """Every build sets OMP_NUM_THREADS=1 for the solvers it creates, and leaves a value the
    user set alone."""
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    nbo._build(two_uav, ProblemStructure(2, 2, 2, 0, own_sensor_only=True))
    assert os.environ["OMP_NUM_THREADS"] == "1"
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    nbo.one_solver_thread()
    assert os.environ["OMP_NUM_THREADS"] == "3"
