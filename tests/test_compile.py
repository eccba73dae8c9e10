"""Compiled NLPs: same solution as the uncompiled solver, the cache is reused, a corrupt cache
is detected and rebuilt, no compiler means the uncompiled solver, and nothing is loaded from
a cache folder or file another user could have written.

The problem is the smallest real NBO NLP (2 UAVs, 1 target, H = 2, agent frame) compiled
at -O0, so that the two compilations of this module take seconds, not minutes.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import stat
import subprocess
import tempfile
import warnings

import casadi as ca
import numpy as np
import pytest

from nbo_casadi import compile as cc
from nbo_casadi import nbo
from nbo_casadi.comm import CommParams
from nbo_casadi.nbo import PlanInputs, ProblemStructure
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
    """A cache folder holding one compiled library (built once for the module); the folder
    is created by the build."""
    folder = tmp_path_factory.mktemp("nbo_cache") / "cache"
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
def test_key_depends_on_structure_code_options_and_flags(problem, two_uav):
    key = cc.structure_key(problem.nlp, problem.options, FLAGS)
    assert key == cc.structure_key(problem.nlp, dict(problem.options), FLAGS)
    # run-time settings are applied at load: one library serves every tolerance
    assert key == cc.structure_key(problem.nlp, {**problem.options, "ipopt.tol": 1e-3}, FLAGS)
    lbfgs = {**problem.options, "ipopt.hessian_approximation": "limited-memory"}
    assert key != cc.structure_key(problem.nlp, lbfgs, FLAGS)
    assert key != cc.structure_key(problem.nlp, problem.options, ("-O2",))
    other = nbo._build(problem.scenario, ProblemStructure(2, 1, 2, 0))  # all sensors: other NLP
    assert key != cc.structure_key(other.nlp, other.options, FLAGS)


@needs_compiler
def test_cached_library_runs_under_the_loaded_options(problem, params, cache, monkeypatch):
    """A library compiled under one set of IPOPT settings obeys those it is loaded with."""
    folder, _, first = cache
    monkeypatch.setattr(subprocess, "run", None)  # no compiler may run
    options = {**problem.options, "ipopt.max_iter": 1}
    solver, info = cc.compiled_nlpsol("nbo", problem.nlp, options, folder, FLAGS)
    assert info.cache_hit and info.library == first.library
    p, x0 = params
    solver(x0=x0, p=p, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    assert solver.stats()["return_status"] == "Maximum_Iterations_Exceeded"
    assert solver.stats()["iter_count"] == 1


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


def test_several_functions_compile_into_one_library(tmp_path):
    """The shared-plan scorer's functions (belief, prefix, suffixes) are built together:
    one library holds each by its name, each computes what its SX function does, and the
    same tuple is a cache hit."""
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y")
    fns = (
        ca.Function("nbo_test_first", [x, y], [ca.sumsqr(x) * y]),
        ca.Function("nbo_test_second", [x], [ca.sin(x) + x[0]]),
    )
    compiled, info = cc.compiled_functions(fns, tmp_path, FLAGS)
    assert info.compiled and not info.cache_hit and len(list(tmp_path.glob("*.so"))) == 1
    assert [f.name() for f in compiled] == ["nbo_test_first", "nbo_test_second"]
    assert all(f.class_name() != "SXFunction" for f in compiled)
    v = np.array([0.5, -1.0, 2.0])
    assert float(compiled[0](v, 3.0)) == pytest.approx(3.0 * 5.25, rel=1e-14)
    np.testing.assert_allclose(np.asarray(compiled[1](v)).ravel(), np.sin(v) + 0.5, rtol=1e-14)
    again, info2 = cc.compiled_functions(fns, tmp_path, FLAGS)
    assert info2.cache_hit and info2.library == info.library


# ----- safety: nothing is loaded from where another user could have written -----------------
@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """This test's own fallback folder: a fresh private temporary folder under tmp_path."""
    (tmp_path / "tmp").mkdir(mode=0o700)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    monkeypatch.setattr(cc, "_fallback", None)
    return tmp_path / "tmp"


@pytest.fixture
def loads(monkeypatch):
    """The (path, lstat) of every library loaded through ``ca.nlpsol`` / ``ca.external``."""
    seen = []
    nlpsol, external = ca.nlpsol, ca.external

    def record(path):
        if isinstance(path, str) and path.endswith(".so"):
            seen.append((path, os.lstat(path)))

    def nlpsol_(name, plugin, problem, *args):
        record(problem)
        return nlpsol(name, plugin, problem, *args)

    def external_(name, path, *args):
        record(path)
        return external(name, path, *args)

    monkeypatch.setattr(ca, "nlpsol", nlpsol_)
    monkeypatch.setattr(ca, "external", external_)
    return seen


def _copy_cache(first, folder):
    """A copy of the module's cached library and its record in ``folder``."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    library = folder / first.library.name
    shutil.copy(first.library, library)
    shutil.copy(first.library.with_suffix(".json"), library.with_suffix(".json"))
    return library


def _private(st):
    return st.st_uid == os.geteuid() and not st.st_mode & 0o022 and stat.S_ISREG(st.st_mode)


@needs_compiler
def test_a_fresh_cache_folder_and_its_files_are_private(cache):
    folder, _, info = cache
    assert stat.S_IMODE(os.lstat(folder).st_mode) == 0o700
    files = list(folder.iterdir())
    assert {p.suffix for p in files} == {".so", ".json", ".lock"}
    for path in files:
        st = os.lstat(path)
        assert stat.S_ISREG(st.st_mode) and stat.S_IMODE(st.st_mode) in (0o600, 0o700), path
    assert stat.S_IMODE(os.lstat(info.library).st_mode) == 0o700


@needs_compiler
def test_private_modes_do_not_depend_on_the_umask(tmp_path):
    x = ca.SX.sym("x")
    folder = tmp_path / "a" / "b" / "cache"  # missing parents are created private too
    old = os.umask(0)
    try:
        _, info = cc.compiled_function(ca.Function("square", [x], [x**2]), folder, FLAGS)
    finally:
        os.umask(old)
    assert info.compiled
    for path in (tmp_path / "a", tmp_path / "a" / "b", folder):
        assert stat.S_IMODE(os.lstat(path).st_mode) == 0o700, path
    assert {stat.S_IMODE(os.lstat(p).st_mode) for p in folder.iterdir()} == {0o600, 0o700}


@needs_compiler
def test_world_writable_cache_folder_is_refused_and_the_run_completes(
    problem, params, cache, tmp_path, private_tmp, loads, monkeypatch
):
    """A 0777 folder holding a valid-looking library: refused with a warning, the library
    built afresh in a private folder, the same result as through the trusted cache."""
    folder, trusted, first = cache
    shared = tmp_path / "shared"
    planted = _copy_cache(first, shared)
    shared.chmod(0o777)
    monkeypatch.setenv(cc.COMPILE_ENV, "1")
    monkeypatch.setenv(cc.CACHE_ENV, str(shared))
    monkeypatch.setattr(cc, "DEFAULT_FLAGS", FLAGS)
    built = nbo._build(problem.scenario, problem.structure)
    p, x0 = params
    with pytest.warns(cc.UnsafeCacheWarning) as caught:
        result = built.solve(p, x0)
    message = str(caught[0].message)
    assert str(shared) in message and "writable by group or others" in message
    info = built.solver.info
    assert result.success and info.compiled and not info.cache_hit
    assert info.library.parent.parent == private_tmp  # a fresh library, privately
    assert stat.S_IMODE(os.lstat(info.library.parent).st_mode) == 0o700
    assert loads and all(not path.startswith(str(shared)) for path, _ in loads)
    assert planted.exists()  # not ours to clean up
    expected = dataclasses.replace(built, solver=trusted).solve(p, x0)
    assert result.objective == expected.objective and np.array_equal(result.x, expected.x)


@needs_compiler
@pytest.mark.parametrize("damage", ["symlink", "group-writable", "record-writable", "owner"])
def test_unsafe_cached_files_are_not_loaded(problem, params, cache, tmp_path, loads, damage):
    """A library replaced by a symlink (to a valid library: the checksum matches), made
    group-writable or owned by another user, or a record others may write: not loaded,
    removed and rebuilt in place (the folder itself is private)."""
    folder, trusted, first = cache
    if damage == "owner" and os.geteuid() != 0:
        pytest.skip("only root can create files owned by another user")
    library = _copy_cache(first, tmp_path / "cache")
    meta = library.with_suffix(".json")
    if damage == "symlink":
        library.unlink()
        library.symlink_to(first.library)
    elif damage == "group-writable":
        library.chmod(0o770)
    elif damage == "record-writable":
        meta.chmod(0o666)
    else:
        os.chown(library, 65534, 65534)
    unsafe = meta if damage == "record-writable" else library
    with pytest.warns(cc.UnsafeCacheWarning, match=re.escape(f"not loading {unsafe}: it ")):
        solver, info = cc.compiled_nlpsol(
            "nbo", problem.nlp, problem.options, library.parent, FLAGS
        )
    assert info.compiled and info.rebuilt and not info.cache_hit
    assert info.library == library and _private(os.lstat(library))
    assert loads and all(_private(st) for _, st in loads)  # never the unsafe file
    assert first.library.exists()  # the symlink's target is left alone
    x_new, f_new = _solve(problem, solver, params)
    x_ref, f_ref = _solve(problem, trusted, params)
    assert f_new == f_ref and np.array_equal(x_new, x_ref)


@needs_compiler
@pytest.mark.parametrize(
    "case",
    ["symlink", "owner", "open parent", "link to open parent", "lock symlink", "under a file"],
)
def test_unsafe_cache_folders_are_refused(
    problem, params, cache, tmp_path, private_tmp, loads, monkeypatch, case
):
    """A cache folder that is a symlink, is another user's, or lies in a folder others can
    write without the sticky bit (directly or through a symlink) is never loaded from, nor
    one that cannot be used (its lock is a symlink, which is not followed; it cannot be
    created): a warning, and without a compiler the run goes on uncompiled."""
    folder, _, first = cache
    if case == "owner" and os.geteuid() != 0:
        pytest.skip("only root can create files owned by another user")
    real = tmp_path / "real"
    _copy_cache(first, real)
    victim = tmp_path / "victim"
    victim.write_text("untouched")
    if case == "symlink":
        target = tmp_path / "link"
        target.symlink_to(real)
    elif case == "owner":
        target = real
        os.chown(real, 65534, 65534)
    elif case == "lock symlink":
        target = real
        (real / first.library.with_suffix(".lock").name).symlink_to(victim)
    elif case == "under a file":
        target = victim / "cache"
    else:
        (tmp_path / "open").mkdir()
        (tmp_path / "open").chmod(0o777)
        shutil.move(real, tmp_path / "open" / "cache")
        target = tmp_path / "open" / "cache"
        if case == "link to open parent":
            (tmp_path / "link").symlink_to(tmp_path / "open")
            target = tmp_path / "link" / "cache"
    reason = {
        "symlink": "is a symlink",
        "owner": "owned by uid 65534",
        "open parent": "without the sticky bit",
        "link to open parent": "without the sticky bit",
        "lock symlink": "cannot be used .*symbolic links",
        "under a file": "cannot be created",
    }[case]
    monkeypatch.setattr(cc, "find_compiler", lambda: None)
    with pytest.warns(cc.UnsafeCacheWarning, match=reason) as caught:
        solver, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, target, FLAGS)
    assert str(target) in str(caught[0].message)
    assert not info.compiled and "compiler" in info.reason and not loads
    assert victim.read_text() == "untouched"
    x, f = _solve(problem, solver, params)
    x_ref, f_ref = _solve(problem, problem.solver, params)
    assert f == f_ref and np.array_equal(x, x_ref)


@needs_compiler
@pytest.mark.parametrize("case", ["sticky parent", "link to a private folder's child"])
def test_safe_cache_folders_are_used(problem, cache, tmp_path, loads, monkeypatch, case):
    """A private folder in a sticky world-writable one (like /tmp), or reached through a
    symlink higher up, is a cache like any other: loaded without a warning or a compiler."""
    folder, _, first = cache
    if case == "sticky parent":
        (tmp_path / "sticky").mkdir()
        (tmp_path / "sticky").chmod(0o1777)
        target = tmp_path / "sticky" / "cache"
        _copy_cache(first, target)
    else:
        _copy_cache(first, tmp_path / "real" / "cache")
        (tmp_path / "real").chmod(0o700)
        (tmp_path / "link").symlink_to(tmp_path / "real")
        target = tmp_path / "link" / "cache"
    monkeypatch.setattr(cc, "find_compiler", lambda: None)
    with warnings.catch_warnings():
        warnings.simplefilter("error", cc.UnsafeCacheWarning)
        _, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, target, FLAGS)
    assert info.compiled and info.cache_hit
    assert [path for path, _ in loads] == [str(target / first.library.name)]


def _wait_for(predicate, seconds: float = 240.0, step: float = 0.2):
    import time

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return False


@needs_compiler
def test_background_compile_solves_uncompiled_then_loads_the_library(problem, params, tmp_path):
    """In the background the first call returns the uncompiled solver at once; a detached
    process builds the library (holding the key's lock), which is then loaded, gives the
    uncompiled solution and is a cache hit for the next process."""
    folder = tmp_path / "cache"
    solver, info = cc.compiled_nlpsol(
        "nbo", problem.nlp, problem.options, folder, FLAGS, background=True
    )
    assert info.pending and not info.compiled and info.reason == cc.BUILDING
    assert solver.get_function("nlp_hess_l").class_name() == "SXFunction"
    x_plain, f_plain = _solve(problem, solver, params)  # solves while gcc runs

    def load(path):
        return ca.nlpsol("nbo", "ipopt", str(path), problem.options)

    found = {}

    def built():
        found["solver"], found["info"] = cc.poll_background(info, load)
        return found["solver"] is not None or not found["info"].pending

    assert _wait_for(built), "the background compile did not finish"
    assert found["info"].compiled and found["solver"] is not None, found["info"].reason
    x, f = _solve(problem, found["solver"], params)
    assert f == pytest.approx(f_plain, rel=1e-12)
    np.testing.assert_allclose(x, x_plain, atol=1e-9)
    assert not [p for p in folder.iterdir() if p.name.startswith(".build_")]  # cleaned up
    _, again = cc.compiled_nlpsol(
        "nbo", problem.nlp, problem.options, folder, FLAGS, background=True
    )
    assert again.compiled and again.cache_hit


@needs_compiler
def test_a_lazy_solver_switches_to_the_background_library_between_solves(
    problem, params, tmp_path, monkeypatch
):
    monkeypatch.setenv(cc.COMPILE_ENV, "1")  # the default: background
    monkeypatch.setenv(cc.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(cc, "DEFAULT_FLAGS", FLAGS)
    monkeypatch.setattr(cc, "POLL_SECONDS", 0.0)
    assert cc.compile_mode() == "background" and cc.background_allowed()
    lazy = cc.LazySolver("nbo", problem.nlp, problem.options)
    x_first, f_first = _solve(problem, lazy, params)
    assert lazy.info.pending and not lazy.info.compiled

    def switched():
        _solve(problem, lazy, params)
        return lazy.info.compiled

    assert _wait_for(switched), lazy.info.reason
    x, f = _solve(problem, lazy, params)
    assert f == pytest.approx(f_first, rel=1e-12)
    assert lazy.get_function("nlp_hess_l").class_name() != "SXFunction"


def test_compile_modes(monkeypatch):
    for value, mode in [("wait", "wait"), ("1", "background"), ("on", "background")]:
        monkeypatch.setenv(cc.COMPILE_ENV, value)
        assert cc.compile_mode() == mode and cc.compile_enabled()
    monkeypatch.setenv(cc.COMPILE_ENV, "0")
    assert cc.compile_mode() == "off" and not cc.background_allowed()


def test_build_folders_of_dead_compiles_are_removed_only_when_stale(tmp_path):
    import time

    stale, fresh = tmp_path / ".build_dead", tmp_path / ".build_running"
    stale.mkdir()
    fresh.mkdir()
    old = time.time() - cc.STALE_BUILD_SECONDS - 60
    os.utime(stale, (old, old))
    cc._remove_stale_builds(tmp_path)
    assert not stale.exists() and fresh.exists()
