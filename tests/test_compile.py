"""Compiled NLPs: same solution as the uncompiled solver, the cache is reused, a corrupt cache
is detected and rebuilt, and no compiler means the uncompiled solver.

The problem is the smallest real NBO NLP (2 UAVs, 1 target, H = 2, agent frame) compiled
at -O0, so that the two compilations of this module take seconds, not minutes.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from nbo_casadi import compile as cc
from nbo_casadi import nbo
from nbo_casadi.nbo import CommParams, PlanInputs, ProblemStructure
from nbo_casadi.scenario import replace
from nbo_casadi.simulation import prior_covariance

FLAGS = ("-O0",)
needs_compiler = pytest.mark.skipif(cc.find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def problem(two_uav):
    s = replace(two_uav, **{"planner.horizon": 2, "planner.history": 0})
    data = s.to_dict()
    data["targets"] = data["targets"][:1]
    data["n_targets"] = 1
    from nbo_casadi.scenario import parse_scenario

    s = parse_scenario(data, "one-target")
    return nbo._build(s, ProblemStructure(2, 1, 2, 0, own_sensor_only=True))


@pytest.fixture(scope="module")
def params(problem):
    s = problem.scenario
    uavs = np.array([[-100.0, -300.0, 20.0, np.pi / 2], [100.0, -300.0, 20.0, np.pi / 2]])
    target = np.array([[60.0, 0.0, 3.0, 3.0]])
    inputs = PlanInputs(
        uavs,
        target,
        prior_covariance(s)[None],
        np.zeros((0, 2, 2)),
        np.zeros((0, 1, 2)),
        np.array([1.0, 0.0]),
        1.0,
    )
    comm = CommParams.none(problem.structure)
    comm.weights[:, 1, 0] = 1.0  # book UAV 1's observation at both steps
    comm.link_use[:, 0] = 1.0
    return problem.pack_params(inputs, comm), problem.initial_guess(uavs, None)


@pytest.fixture(scope="module")
def cache(tmp_path_factory, problem):
    """A cache folder holding one compiled library (built once for the module)."""
    folder = tmp_path_factory.mktemp("nbo_cache")
    solver, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, folder, FLAGS)
    return folder, solver, info


def _solve(problem, solver, params):
    p, x0 = params
    sol = solver(x0=x0, p=p, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    assert solver.stats()["return_status"] == "Solve_Succeeded"
    return np.asarray(sol["x"]).ravel(), float(sol["f"])


@needs_compiler
def test_compiled_and_uncompiled_give_the_same_solution(problem, params, cache):
    _, solver, info = cache
    assert info.compiled and not info.cache_hit and info.library.exists()
    x_plain, f_plain = _solve(problem, problem.solver, params)
    x_comp, f_comp = _solve(problem, solver, params)
    assert f_comp == pytest.approx(f_plain, rel=1e-8)
    scale = np.maximum(1.0, np.abs(x_plain))
    assert np.max(np.abs(x_comp - x_plain) / scale) < 1e-5
    # and it really is the library: the Hessian comes from an external function
    assert solver.get_function("nlp_hess_l").class_name() != "SXFunction"


@needs_compiler
def test_second_build_uses_the_cache_and_does_not_compile(problem, params, cache, monkeypatch):
    folder, _, first = cache

    def no_compiler(*args, **kwargs):
        raise AssertionError("the compiler ran although the library is cached")

    monkeypatch.setattr(subprocess, "run", no_compiler)
    solver, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, folder, FLAGS)
    assert info.compiled and info.cache_hit and not info.rebuilt
    assert info.library == first.library and info.key == first.key
    x1, f1 = _solve(problem, cache[1], params)
    x2, f2 = _solve(problem, solver, params)
    assert f2 == f1 and np.array_equal(x1, x2)


@needs_compiler
def test_key_depends_on_structure_options_and_flags(problem, two_uav):
    key = cc.structure_key(problem.nlp, problem.options, FLAGS)
    assert key == cc.structure_key(problem.nlp, dict(problem.options), FLAGS)
    assert key != cc.structure_key(problem.nlp, {**problem.options, "ipopt.tol": 1e-3}, FLAGS)
    assert key != cc.structure_key(problem.nlp, problem.options, ("-O2",))
    other = nbo._build(problem.scenario, ProblemStructure(2, 1, 2, 0))  # all sensors: other NLP
    assert key != cc.structure_key(other.nlp, other.options, FLAGS)


@needs_compiler
@pytest.mark.parametrize("damage", ["garbage", "truncated", "metadata"])
def test_corrupt_cache_is_detected_and_rebuilt(problem, params, tmp_path, cache, damage):
    folder, _, first = cache
    # a private copy of the cache, damaged
    library = tmp_path / first.library.name
    meta = library.with_suffix(".json")
    library.write_bytes(first.library.read_bytes())
    meta.write_text(first.library.with_suffix(".json").read_text())
    if damage == "garbage":
        library.write_bytes(b"\x7fELF not really a library")
    elif damage == "truncated":
        library.write_bytes(first.library.read_bytes()[:4096])
    else:
        meta.write_text("{not json")
    solver, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, tmp_path, FLAGS)
    assert info.compiled and info.rebuilt and not info.cache_hit
    x_new, f_new = _solve(problem, solver, params)
    x_ref, f_ref = _solve(problem, problem.solver, params)
    assert f_new == pytest.approx(f_ref, rel=1e-8)
    # the rebuilt library is valid: the next build is a plain cache hit
    _, again = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, tmp_path, FLAGS)
    assert again.cache_hit and not again.rebuilt


def test_without_a_compiler_the_uncompiled_solver_is_used(problem, params, tmp_path, monkeypatch):
    monkeypatch.setattr(cc, "find_compiler", lambda: None)
    solver, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, tmp_path, FLAGS)
    assert not info.compiled and "compiler" in info.reason
    assert list(tmp_path.glob("*.so")) == []
    x, f = _solve(problem, solver, params)
    x_ref, f_ref = _solve(problem, problem.solver, params)
    assert f == f_ref and np.array_equal(x, x_ref)


def test_compile_is_on_by_default_and_can_be_switched_off(monkeypatch):
    monkeypatch.delenv(cc.COMPILE_ENV, raising=False)
    assert cc.compile_enabled()
    for off in ("0", "off", "No", "false "):
        monkeypatch.setenv(cc.COMPILE_ENV, off)
        assert not cc.compile_enabled()
    monkeypatch.setenv(cc.COMPILE_ENV, "1")
    assert cc.compile_enabled()


@needs_compiler
def test_built_problem_compiles_lazily_on_first_solve(problem, params, cache, monkeypatch):
    folder, _, first = cache
    monkeypatch.setenv(cc.COMPILE_ENV, "1")
    monkeypatch.setenv(cc.CACHE_ENV, str(folder))
    monkeypatch.setattr(cc, "DEFAULT_FLAGS", FLAGS)
    built = nbo._build(problem.scenario, problem.structure)
    assert isinstance(built.solver, cc.LazySolver) and built.solver.info is None
    p, x0 = params
    result = built.solve(p, x0)
    assert result.success
    assert built.solver.info.compiled and built.solver.info.cache_hit
    assert built.solver.info.library == first.library


@needs_compiler
def test_too_large_problems_stay_uncompiled(problem, tmp_path):
    solver, info = cc.compiled_nlpsol(
        "nbo", problem.nlp, problem.options, tmp_path, FLAGS, max_instructions=10
    )
    assert not info.compiled and "too large" in info.reason
    assert list(tmp_path.glob("*.so")) == []
    assert solver.get_function("nlp_hess_l").class_name() == "SXFunction"


@needs_compiler
def test_compiled_function_matches_and_is_cached(problem, params, tmp_path):
    """The fast search scores candidates with the nested objective compiled on its own
    (the lifted NLP's f is not J): same values as the SX function, reused from the cache,
    rebuilt when the library is damaged."""
    p, x0 = params
    fn = problem.objective_fn
    compiled, info = cc.compiled_function(fn, tmp_path, FLAGS)
    assert info.compiled and not info.cache_hit
    assert float(compiled(x0, p)) == pytest.approx(float(fn(x0, p)), rel=1e-12)
    batch = np.column_stack([p, p * 1.01])
    np.testing.assert_allclose(compiled.map(2)(x0, batch), fn.map(2)(x0, batch), rtol=1e-12)
    again, info2 = cc.compiled_function(fn, tmp_path, FLAGS)
    assert info2.cache_hit and info2.library == info.library
    info.library.unlink()  # a new file (the loaded library's pages stay mapped)
    info.library.write_bytes(b"not a library")
    rebuilt, info3 = cc.compiled_function(fn, tmp_path, FLAGS)
    assert info3.compiled and info3.rebuilt and not info3.cache_hit
    assert float(rebuilt(x0, p)) == pytest.approx(float(fn(x0, p)), rel=1e-12)
