"""Shared fixtures: small scenes that build and solve in well under a second."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from nbo_casadi.scenario import load_scenario, replace

# the suite never waits for gcc: uncompiled NLPs (also in the CLI subprocesses it starts);
# the compile tests build their own small libraries explicitly
os.environ["NBO_COMPILE"] = "0"

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def load_tool(name: str):
    """``tools/<name>.py`` as a module, executed afresh (registered under its name: the
    dataclasses of a tool look their module up there)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def assert_split_is_casadis_own(problem, x: np.ndarray, p: np.ndarray, rng) -> None:
    """The gradient and Lagrangian Hessian ``problem`` gives IPOPT split at its target block
    (``grad_f``, ``hess_lag``) equal those CasADi derives from the whole graph, with the same
    sparsity, at the plan ``x`` moved at random (with random multipliers)."""
    import casadi as ca

    from nbo_casadi.compile import library_options

    assert {"grad_f", "hess_lag"} <= set(problem.options)
    own = ca.nlpsol("own", "ipopt", problem.nlp, library_options(problem.options))
    xn = problem.nlp_x0(x, p)
    xn = xn + rng.normal(0, 0.5, xn.size)
    lam_f, lam_g = rng.uniform(0.5, 2.0), rng.normal(0, 10, problem.nlp["g"].numel())
    f_own, g_own = own.get_function("nlp_grad_f")(xn, p)
    f_split, g_split = problem.options["grad_f"](xn, p)
    assert float(f_split) == pytest.approx(float(f_own), rel=1e-12)
    np.testing.assert_allclose(np.asarray(g_split), np.asarray(g_own), rtol=1e-10, atol=1e-9)
    h_own = own.get_function("nlp_hess_l")(xn, p, lam_f, lam_g)
    h_split = problem.options["hess_lag"](xn, p, lam_f, lam_g)
    assert h_split.sparsity() == h_own.sparsity()
    scale = np.max(np.abs(h_own.nonzeros()))
    np.testing.assert_allclose(h_split.nonzeros(), h_own.nonzeros(), atol=1e-10 * scale)


def assert_scorer_is_true_cost(problem, inputs, step: int, x: np.ndarray, rng) -> None:
    """The split comm scorer (``search.SequenceScorer``) of ``problem`` at the plan ``x``
    gives 12 random sequences the true cost ``search.true_cost`` gives them, and they cost
    differently."""
    from nbo_casadi.search import SequenceScorer, true_cost

    scorer = SequenceScorer(problem, inputs, 0, step, x)
    assert scorer.split
    batch = [tuple(int(rng.integers(len(o))) for o in scorer.options) for _ in range(12)]
    got = scorer.evaluate(batch)
    want = [true_cost(problem, x, inputs, 0, scorer.sequence(b))[0] for b in batch]
    assert len({round(w, 6) for w in want}) > 6  # the sequences cost differently
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


# the scenes as the paper models them: no minimum separation (the shipped files set one). The
# model tests check this NLP against the independent reference; test_separation.py turns it on.
PAPER_MODEL = {"uav.min_separation": 0.0}


@pytest.fixture
def crash_at_step(monkeypatch):
    """``crash_at_step(n)``: the simulation's act step raises RuntimeError("injected") on its
    n-th call, so a run stops after n - 1 completed steps."""
    import nbo_casadi.simulation as simulation

    def arm(n: int) -> None:
        original, calls = simulation.act, {"n": 0}

        def act_then_crash(state, decisions):
            calls["n"] += 1
            if calls["n"] == n:
                raise RuntimeError("injected")
            return original(state, decisions)

        monkeypatch.setattr(simulation, "act", act_then_crash)

    return arm


@pytest.fixture(scope="session")
def two_uav():
    return load_scenario(SCENARIOS / "two_uav.yaml", PAPER_MODEL)


@pytest.fixture(scope="session")
def three_uav():
    return load_scenario(SCENARIOS / "three_uav.yaml", PAPER_MODEL)


@pytest.fixture(scope="session")
def tiny(two_uav):
    """two_uav with H = 3, L = 0 and exhaustive search: 8 comm sequences per decision."""
    return replace(
        two_uav,
        steps=3,
        **{"planner.horizon": 3, "planner.history": 0, "planner.search": "exhaustive"},
    )


def skip_or_fail(why: str | None, env: str, hint: str = "") -> None:
    """An optional dependency's gate: nothing when ``why`` is None (it is there); else skip
    the test, or fail it when the environment variable ``env`` is "1" (.ci/run sets these
    once it has installed the dependency), so a CI log says "passed" only where it ran."""
    if why is None:
        return
    if os.environ.get(env) == "1":
        pytest.fail(f"{why}, but {env}=1 says it is installed")
    pytest.skip(f"{why}{hint}")


def stone_soup(module: str = "stonesoup"):
    """A Stone Soup module, or the test skips (fails with NBO_REQUIRE_STONESOUP=1: .ci/run
    sets it, the test extra installs Stone Soup)."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        skip_or_fail(
            f"Stone Soup cannot be imported ({exc})",
            "NBO_REQUIRE_STONESOUP",
            "; pip install -e '.[test]' installs it",
        )
