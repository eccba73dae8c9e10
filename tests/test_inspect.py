"""nbo-inspect: the NLP it shows is the one the policy solves, element names point at the
right entries, structure counts match hand counts, the export reloads, and the CLI's exits."""

from __future__ import annotations

import json
import math
from dataclasses import replace as replace_dc
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yaml

from nbo_casadi import compile as cc
from nbo_casadi import nbo as nbo_module
from nbo_casadi import reference
from nbo_casadi.cli import inspect_main
from nbo_casadi.comm import comm_sequences, encode_comm
from nbo_casadi.inspection import (
    STATE_NAMES,
    decode_comm,
    export,
    g_names,
    inspect,
    label,
    p_names,
    x_names,
)
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.scenario import replace
from nbo_casadi.simulation import run


def seq_label(seq):
    return " ".join("-" if d is None else f"{d[0]}/{d[1]}" for d in seq)


@pytest.fixture(scope="module")
def three_l1(three_uav):
    return replace(three_uav, steps=3, **{"planner.horizon": 3, "planner.history": 1})


@pytest.fixture(scope="module")
def tiny_file(tiny, tmp_path_factory):
    """The tiny scene as a scenario file, for the CLI."""
    path = tmp_path_factory.mktemp("scen") / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny.to_dict()))
    return str(path)


@pytest.fixture(scope="module")
def tiny_inspect(tiny):
    """(report, problem, records) of agent 1 at step 2, solved to a tight tolerance (the
    reference comparison below re-simulates the controls: the shooting states must meet the
    dynamics closely)."""
    tight = replace(
        tiny, **{"solver.tol": 1e-8, "solver.acceptable_tol": 1e-6, "solver.acceptable_iter": 15}
    )
    return inspect(tight, agent=1, step=2, solve=True)


# ----- names point at the right entries -----------------------------------------------------
def test_greedy_nlp_names_its_obstacle_parameters(three_l1):
    """Greedy's NLP (one UAV, the others as moving obstacles) names every parameter, the
    obstacles' states last."""
    sc = replace(three_l1, **{"uav.min_separation": 25.0})
    st = ProblemStructure(1, sc.n_targets, sc.horizon, sc.history, n_obstacles=2)
    problem = build_problem(sc, st)
    pn = p_names(problem)
    assert len(pn) == problem.n_p and len(set(pn)) == problem.n_p and all(pn)
    a, b = problem.p_groups["obstacles"]
    assert pn[a:b] == [f"obstacles[{k}].{c}" for k in range(2) for c in STATE_NAMES]


def test_names_are_complete_unique_and_match_the_nlp_expressions(three_l1):
    sc = three_l1
    st = ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, sc.history)
    problem = build_problem(sc, st)
    xn, gn, pn = x_names(problem), g_names(problem), p_names(problem)
    for labels, size in ((xn, problem.n_x), (gn, len(problem.lbg)), (pn, problem.n_p)):
        assert len(labels) == size and len(set(labels)) == size and all(labels)
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, problem.n_x) + np.where([n.endswith(".V") for n in xn], 20.0, 0.0)
    p = rng.uniform(0.5, 1.5, len(pn))
    g = np.asarray(
        ca.Function("g", [problem.nlp["x"], problem.nlp["p"]], [problem.nlp["g"]])(x, p)
    ).ravel()
    X = dict(zip(xn, x, strict=True))
    P = dict(zip(pn, p, strict=True))
    G = dict(zip(gn, g, strict=True))
    T, grav = sc.T, sc.g
    # hand-derived defects of UAV 2, plan step 1 (node 1 -> 2)
    s = [X[f"states[2][1].{c}"] for c in ("p", "q", "V", "theta")]
    f, phi = X["controls[2][1].f"], X["controls[2][1].phi"]
    assert G["dynamics[2][1].p"] == pytest.approx(
        X["states[2][2].p"] - (s[0] + s[2] * T * math.cos(s[3]))
    )
    assert G["dynamics[2][1].V"] == pytest.approx(X["states[2][2].V"] - (s[2] + f * T))
    assert G["dynamics[2][1].theta"] == pytest.approx(
        X["states[2][2].theta"] - (s[3] + grav * T * math.tan(phi) / s[2])
    )
    # step 0 starts from the parameter s0
    s0 = [P[f"s0[0].{c}"] for c in ("p", "q", "V", "theta")]
    assert G["dynamics[0][0].q"] == pytest.approx(
        X["states[0][1].q"] - (s0[1] + s0[2] * T * math.sin(s0[3]))
    )
    # links at plan steps 1 and 2: link_use * (d^2 / d_c^2 - 1)
    for k, (a, b) in ((1, (0, 2)), (2, (0, 2)), (2, (1, 2)), (1, (0, 1))):
        d2 = (X[f"states[{a}][{k}].p"] - X[f"states[{b}][{k}].p"]) ** 2 + (
            X[f"states[{a}][{k}].q"] - X[f"states[{b}][{k}].q"]
        ) ** 2
        assert G[f"link_length[{k}]({a},{b})"] == pytest.approx(
            P[f"link_use[{k}]({a},{b})"] * (d2 / sc.comm_range**2 - 1)
        )


def test_parameter_names_match_pack_params(three_l1):
    sc = three_l1
    st = ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, sc.history)
    problem = build_problem(sc, st)
    rng = np.random.default_rng(5)
    N, M, L = st.n_uavs, st.n_targets, st.history
    inputs = PlanInputs(
        rng.normal(size=(N, 4)),
        rng.normal(size=(M, 4)),
        rng.normal(size=(M, 4, 4)),
        rng.normal(size=(L, N, 2)),
        rng.normal(size=(L, M, 2)),
        np.array([0.0, 1.0, 0.0]),
        7.0,
    )
    seq = ((2, 1), (1, 0), None)
    positions = np.zeros((st.horizon + 1, N, 2))
    positions[:, :, 0] = [0.0, 100.0, 200.0]
    comm = encode_comm(st, 0, seq, positions, sc.comm_range)
    p = problem.pack_params(inputs, comm)
    P = dict(zip(p_names(problem), p, strict=True))
    assert P["s0[1].V"] == inputs.uav_states[1, 2]
    assert P["xi0[1].vy"] == inputs.track_means[1, 3]
    assert P["P0[1][2,3]"] == inputs.track_covs[1][2, 3]
    assert P["hist_pos[t-1][2].y"] == inputs.uav_history[0, 2, 1]
    assert P["hist_xi[t-1][1].x"] == inputs.track_history[0, 1, 0]
    assert P["sense[1]"] == 1.0 and P["beta"] == 7.0
    assert P["comm_w[0](g=2,lag=1)"] == 1.0 and P["comm_w[1](g=1,lag=0)"] == 1.0
    assert sum(v for k, v in P.items() if k.startswith("comm_w")) == 2.0
    # 0 -> 2: relay via 1 (100 + 100 m) ties the direct 200 m link; 0 -> 1 is direct
    assert P["link_use[1](0,1)"] == 1.0
    decoded = decode_comm(problem, p)
    assert [d["message"] for d in decoded] == [[2, 1], [1, 0], None]


def test_decode_round_trips_every_candidate(three_l1):
    sc = three_l1
    st = ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, sc.history)
    problem = build_problem(sc, st)
    positions = np.zeros((st.horizon + 1, st.n_uavs, 2))
    positions[:, :, 0] = [0.0, 300.0, 2000.0]  # UAV 2 is out of everyone's range
    inputs = PlanInputs(
        np.zeros((3, 4)),
        np.zeros((2, 4)),
        np.zeros((2, 4, 4)),
        np.zeros((1, 3, 2)),
        np.zeros((1, 2, 2)),
        np.ones(3),
        1.0,
    )
    seqs = comm_sequences(1, st, step=4)
    assert len(seqs) == (1 + 2 * 2) ** 3
    for seq in seqs:
        p = problem.pack_params(inputs, encode_comm(st, 1, seq, positions, sc.comm_range))
        want = " ".join("-" if d is None else ("X" if d[0] == 2 else f"{d[0]}/{d[1]}") for d in seq)
        assert label(decode_comm(problem, p)) == want


# ----- sizes, structure, candidates --------------------------------------------------------
def test_report_sizes_and_hand_counted_jacobian(tiny_inspect, tiny):
    report, problem, records = tiny_inspect
    N, H = tiny.n_uavs, tiny.horizon
    groups = {r["group"]: r for r in report["variables"]}
    assert groups["controls[0]"]["size"] == 2 * H and groups["states[1]"]["size"] == 4 * H
    assert groups["controls[1]"]["bounds"]["f"] == [[-tiny.f_max, tiny.f_max, H]]
    assert groups["states[0]"]["bounds"]["V"] == [[tiny.v_min, tiny.v_max, H]]
    assert groups["states[0]"]["bounds"]["p"] == [[-math.inf, math.inf, H]]
    cons = {r["group"]: r for r in report["constraints"]}
    assert cons["dynamics"]["size"] == 4 * N * H
    assert cons["link_length"]["size"] == (H - 1) * N * (N - 1) // 2
    d = report["derivatives"]
    # per UAV: step 0 = I4 + f, phi; steps >= 1 add p<-{p,V,th}, q<-{q,V,th}, V<-V, th<-{th,V}
    hand = N * ((4 + 2) + (H - 1) * (4 + 2 + 9)) + 4 * (H - 1) * N * (N - 1) // 2
    assert d["jacobian_g"]["nnz"] == hand
    # the Hessian counts against a Hessian built here from the NLP's expressions
    lam = ca.SX.sym("lam", len(problem.lbg))
    nlp = problem.nlp
    hess = ca.hessian(nlp["f"] + ca.dot(lam, nlp["g"]), nlp["x"])[0]
    assert d["hessian_lagrangian"]["nnz_full"] == hess.sparsity().nnz()
    assert d["hessian_lagrangian"]["nnz_upper_triangle"] == ca.triu(hess).sparsity().nnz()
    assert all(v > 0 for v in d["instructions"].values())
    assert report["ipopt_options"]["set"]["ipopt.tol"] == 1e-8  # tiny_inspect's tolerance
    assert dict(tiny.solver)["tol"] == 1e-5  # the shipped one
    # exhaustive nbo, N = 2, L = 0: 2^H candidates, every sequence once
    assert report["comm"]["n_candidates"] == 2**H
    want = {seq_label(s) for s in comm_sequences(1, problem.structure, 2)}
    assert set(report["comm"]["candidates"]) == want


def test_step_k_state_is_the_runs_state(tiny):
    """The NLP parameters at --step K are what the run itself had at step K."""
    report, problem, records = inspect(tiny, agent=0, step=2)
    log = run(replace(tiny, steps=3)).steps[2]
    p = records[0].p
    a, b = problem.p_groups["s0"]
    np.testing.assert_allclose(p[a:b].reshape(-1, 4), np.array(log["uavs"]), rtol=1e-12)
    a, b = problem.p_groups["xi0"]
    np.testing.assert_allclose(p[a:b].reshape(-1, 4), np.array(log["tracks"][0]["means"]))
    a, b = problem.p_groups["P0"]
    traces = [np.trace(p[a:b].reshape(-1, 4, 4)[m]) for m in range(tiny.n_targets)]
    np.testing.assert_allclose(traces, log["tracks"][0]["cov_traces"])
    assert "solve" not in report  # nothing was solved without --solve
    assert all(not r.result.success for r in records)


# ----- --solve -----------------------------------------------------------------------------
def test_solve_breakdown_matches_the_reference(tiny_inspect, tiny):
    report, problem, records = tiny_inspect
    s = report["solve"]
    assert s["n_candidates"] == len(records) == 2**tiny.horizon
    best = s["best"]
    # the breakdown adds up to the true cost, which is the minimum over the candidates
    total = sum(sum(r["trace"]) + r["comm"] for r in s["cost_by_step"]) + sum(best["ectg"])
    assert total == pytest.approx(best["true_cost"], rel=1e-12)
    # ... and equals the independent reference at the solved controls
    seq = tuple(None if d is None else tuple(d) for d in best["sequence"])
    labels = report["comm"]["candidates"]  # world numbering
    chosen = next(
        r
        for r, lab in zip(records, labels, strict=True)
        if lab == seq_label(seq) and r.result.success
    )
    # the NLP may be solved with the UAVs renumbered (agent frame); evaluate the reference
    # in the NLP's own numbering: the cost must not depend on the labels
    order = report["uav_order"]
    assert sorted(order) == list(range(tiny.n_uavs))
    me = order.index(1)
    frame_seq = tuple(
        None if d["message"] is None else tuple(d["message"])
        for d in decode_comm(chosen.problem, chosen.p)
    )
    u = chosen.problem.controls(chosen.result.x)
    frame_inputs = _inputs_from_params(chosen.problem, chosen.p)
    j_ref, trace_ref, comm_ref, ectg_ref = reference.nbo_cost(
        tiny, me, u, sequence=frame_seq, **frame_inputs
    )
    # the reference re-simulates the controls; the NLP's shooting states satisfy the dynamics
    # to IPOPT's tolerance, and the cost-to-go is steep in the end positions
    assert best["true_cost"] == pytest.approx(j_ref, rel=1e-8)
    np.testing.assert_allclose(best["ectg"], ectg_ref, rtol=1e-8)
    for k, row in enumerate(s["cost_by_step"]):
        np.testing.assert_allclose(row["trace"], trace_ref[:, k], rtol=1e-9)
        assert row["comm"] == pytest.approx(comm_ref[k], rel=1e-9, abs=1e-12)
        if row["message"] is not None:
            assert row["path"] == [1, row["message"][0]]
    # two UAVs stay within range: every candidate's fixed path is the true one, so the NLP
    # objectives are true costs and the best is their minimum
    ok = [c["nlp_objective"] for c in s["candidates"] if c["status"] == "Solve_Succeeded"]
    assert best["true_cost"] == pytest.approx(min(ok), rel=1e-12)
    assert s["status"] == best["ipopt_status"]


def _inputs_from_params(problem, p):
    s = problem.structure
    N, M, L = s.n_uavs, s.n_targets, s.history

    def grp(name):
        a, b = problem.p_groups[name]
        return np.asarray(p[a:b])

    return {
        "uav_states": grp("s0").reshape(N, 4),
        "track_means": grp("xi0").reshape(M, 4),
        "track_covs": np.array([grp("P0").reshape(M, 4, 4)[m].T for m in range(M)]),
        "uav_history": grp("hist_pos").reshape(L * N, 2).reshape(L, N, 2),
        "track_history": grp("hist_xi").reshape(L * M, 2).reshape(L, M, 2),
        "sense": grp("sense"),
        "beta": float(grp("beta")[0]),
    }


@pytest.mark.parametrize("policy", ["greedy", "fixed", "centralized"])
def test_other_policies_are_inspected_through_the_registry(tiny, policy):
    report, problem, records = inspect(tiny, agent=1, policy=policy, step=1, solve=True)
    assert report["policy"] == policy
    assert report["comm"]["n_candidates"] == 1
    if policy == "greedy":  # an N = 1 problem over the agent's own UAV
        assert report["structure"]["n_uavs"] == 1
        assert report["comm"]["candidates"] == ["- - -"]
    if policy == "centralized":
        a, b = problem.p_groups["sense"]
        assert np.all(records[0].p[a:b] == 1.0)
    assert report["solve"]["best"]["ipopt_status"] == "Solve_Succeeded"


def test_a_shared_plan_is_inspected_and_its_solve_matched(three_uav):
    """The shared-plan frame plans one UAV: its solve is found among the captured ones
    (its controls are not the joint plan's N rows), and the breakdown adds up."""
    sc = replace(three_uav, **{"planner.coordination": "shared"})
    report, problem, records = inspect(sc, agent=0, policy="nbo", step=1, solve=True)
    assert problem.structure.shared_plans and report["structure"]["n_uavs"] == sc.n_uavs
    best = report["solve"]["best"]
    assert best["ipopt_status"] == "Solve_Succeeded"
    total = sum(sum(r["trace"]) + r["comm"] for r in report["solve"]["cost_by_step"])
    assert total + sum(best["ectg"]) == pytest.approx(best["true_cost"], rel=1e-9)


# ----- export, spy, CLI ----------------------------------------------------------------------
def test_export_reloads_and_reproduces_the_solve(tiny, tiny_file, tmp_path):
    out = tmp_path / "exp"
    rc = inspect_main([tiny_file, "--step", "1", "--export", str(out), "--json", "--agent", "1"])
    assert rc == 0
    assert (out / "nbo_nlp.c").stat().st_size > 0 and (out / "nbo_nlp.h").exists()
    code = (out / "nbo_nlp.c").read_text()
    for name in ("nlp_f", "nlp_jac_g", "nlp_hess_l", "nbo_cost_terms"):
        assert name in code
    desc = json.loads((out / "nbo_problem.json").read_text())
    n_x = len(desc["variables"])
    assert [v["index"] for v in desc["variables"]] == list(range(n_x))
    assert {v["group"] for v in desc["variables"]} == {
        "controls[0]",
        "controls[1]",
        "states[0]",
        "states[1]",
    }
    v_bounds = [(v["lb"], v["ub"]) for v in desc["variables"] if v["name"].endswith(".V")]
    assert set(v_bounds) == {(tiny.v_min, tiny.v_max)}
    assert all(
        v["lb"] is None and v["ub"] is None for v in desc["variables"] if v["name"].endswith(".p")
    )
    solver = ca.Function.load(str(out / "nbo_solver.casadi"))

    def vec(name, inf):
        return np.array([inf if v is None else v for v in desc[name]], float)

    sol = solver(
        x0=desc["x0"],
        p=desc["p"],
        lbx=vec("lbx", -np.inf),
        ubx=vec("ubx", np.inf),
        lbg=vec("lbg", -np.inf),
        ubg=vec("ubg", np.inf),
    )
    st = ProblemStructure(tiny.n_uavs, tiny.n_targets, tiny.horizon, tiny.history)
    problem = build_problem(tiny, st)
    direct = problem.solve(np.array(desc["p"]), np.array(desc["x0"]))
    assert float(sol["f"]) == pytest.approx(direct.objective, rel=1e-10)


def test_cli_json_and_spy(tiny_file, tmp_path, capsys):
    png = tmp_path / "spy.png"
    assert inspect_main([tiny_file, "--json", "--spy", str(png)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["derivatives"]["jacobian_g"]["nnz"] > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert inspect_main([tiny_file]) == 0
    text = capsys.readouterr().out
    assert "constraint Jacobian" in text and "comm candidates" in text


def test_cli_set_overrides_the_scenario(tiny_file, capsys):
    assert inspect_main([tiny_file, "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    assert inspect_main([tiny_file, "--json", "--set", "planner.horizon=2"]) == 0
    short = json.loads(capsys.readouterr().out)
    assert default["structure"]["horizon"] != 2 and short["structure"]["horizon"] == 2
    assert short["derivatives"]["n_x"] < default["derivatives"]["n_x"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--set", "planner.horizon=0"], "planner.horizon"),
        (["--set", "nokey"], "KEY=VALUE"),
        (["--agent", "5"], "--agent 5"),
        (["--step", "-1"], "--step -1"),
        (["--spy", "/no/such/dir/x.png"], "--spy"),
    ],
)
def test_cli_bad_input_exits_2(tiny_file, capsys, args, needle):
    assert inspect_main([tiny_file, *args]) == 2
    assert needle in capsys.readouterr().err


def test_cli_bad_scenario_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner: {horizon: 0}\nuavs: []\n")
    assert inspect_main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "planner.horizon" in err
    assert inspect_main([str(tmp_path / "missing.yaml")]) == 2


def test_lifted_nlp_is_named_and_exported_with_its_lifted_start(tiny, tmp_path):
    """With solver.formulation: lifted, the inspected NLP is the lifted one: every variable
    and constraint named once, and the exported x0 (plan + lifted values) reproduces the
    solve when fed to the saved solver."""
    lifted = replace(tiny, **{"solver.formulation": "lifted"})
    path = tmp_path / "lifted.yaml"
    path.write_text(yaml.safe_dump(lifted.to_dict()))
    st = ProblemStructure(tiny.n_uavs, tiny.n_targets, tiny.horizon, tiny.history)
    problem = build_problem(lifted, st)
    assert problem.n_lifted > 0
    xn, gn = x_names(problem), g_names(problem)
    for labels, size in ((xn, len(problem.lbx)), (gn, len(problem.lbg))):
        assert len(labels) == size and len(set(labels)) == size and all(labels)
    out = tmp_path / "exp"
    assert inspect_main([str(path), "--step", "1", "--export", str(out), "--agent", "1"]) == 0
    desc = json.loads((out / "nbo_problem.json").read_text())
    assert len(desc["x0"]) == len(desc["lbx"]) == len(desc["variables"])
    assert "lifted" in {v["group"] for v in desc["variables"]}
    frame = build_problem(lifted, replace_dc(st, own_sensor_only=True))  # what nbo solves
    assert len(frame.lbx) == len(desc["x0"])
    solver = ca.Function.load(str(out / "nbo_solver.casadi"))

    def vec(name, inf):
        return np.array([inf if v is None else v for v in desc[name]], float)

    bounds = {k: vec(k, -np.inf if k.startswith("lb") else np.inf) for k in ("lbx", "ubx")}
    bounds |= {k: vec(k, -np.inf if k.startswith("lb") else np.inf) for k in ("lbg", "ubg")}
    sol = solver(x0=desc["x0"], p=desc["p"], **bounds)
    plan_x0 = np.array(desc["x0"])[: frame.n_x]
    np.testing.assert_allclose(frame.nlp_x0(plan_x0, desc["p"]), desc["x0"], rtol=1e-12)
    direct = frame.solve(np.array(desc["p"]), plan_x0)
    assert float(sol["f"]) == pytest.approx(direct.objective, rel=1e-10)


@pytest.mark.skipif(cc.find_compiler() is None, reason="no C compiler")
def test_inspecting_a_compiled_solver_reports_and_exports_the_sx_nlp(tiny, tmp_path, monkeypatch):
    """Compiling is the default outside the test suite: nbo-inspect must then still count
    instructions, draw sparsity and export (from the same NLP's SX functions)."""
    monkeypatch.setenv(cc.COMPILE_ENV, "wait")  # as nbo-inspect sets it
    monkeypatch.setenv(cc.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(cc, "DEFAULT_FLAGS", ("-O0",))
    small = replace(tiny, **{"planner.horizon": 2})
    nbo_module._cached_build.cache_clear()
    try:
        report, problem, records = inspect(small, agent=1, step=1, solve=True)
        assert report["solver_code"].startswith("compiled C")
        assert report["derivatives"]["instructions"]["nlp_hess_l"] > 0
        files = export(problem, report, records[0], tmp_path / "exp")
        assert Path(files["solver"]).stat().st_size > 0
        assert "nlp_hess_l" in (tmp_path / "exp" / "nbo_nlp.c").read_text()
    finally:
        nbo_module._cached_build.cache_clear()  # later tests build uncompiled again
