"""nbo-mc: seeds, engine independence (1 worker, 2 workers, a real dask cluster), resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from nbo_casadi.cli import EXIT_BAD_INPUT, EXIT_OK, mc_main
from nbo_casadi.montecarlo import (
    Engine,
    ResultsLog,
    StudyError,
    code_version,
    load_study,
    read_results,
    run_study,
    summarize_cells,
)

ROOT = Path(__file__).resolve().parents[1]
TWO_UAV = ROOT / "scenarios" / "two_uav.yaml"


def write_study(folder: Path, runs: int = 3, steps: int = 3, seed: int = 7) -> Path:
    path = folder / "tiny_study.yaml"
    path.write_text(
        f"study: tiny\nscenario: {TWO_UAV}\nseed: {seed}\nruns: {runs}\n"
        f"overrides: {{steps: {steps}, planner: {{horizon: 2, history: 0}}}}\n"
        "grid: {policy: [nbo, greedy]}\n"
    )
    return path


def comparable(records):
    """Per-run results without wall-clock or worker fields, keyed by (cell, index)."""
    return {
        (r["cell"], r["index"]): (r["seed"], r["fingerprint"], r["status"], r["metrics"])
        for r in records
    }


def lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def test_seeds_come_from_the_study_seed_and_index_only(tmp_path):
    study = load_study(write_study(tmp_path, runs=4))
    children = np.random.SeedSequence(7).spawn(4)
    expected = [int(c.generate_state(1, dtype=np.uint64)[0]) for c in children]
    assert study.seeds() == expected
    longer = load_study(write_study(tmp_path, runs=6))
    assert longer.seeds()[:4] == expected  # more runs never change the first ones
    assert load_study(write_study(tmp_path, runs=4, seed=8)).seeds() != expected
    tasks = study.tasks()
    assert len(tasks) == 8 and len({t.key for t in tasks}) == 8
    assert {t.cell for t in tasks} == {"policy=nbo", "policy=greedy"}
    # both cells use the same seed for the same index (paired comparison)
    by = {t.key: t.seed for t in tasks}
    assert all(by[("policy=nbo", i)] == by[("policy=greedy", i)] for i in range(4))


def _start_dask_cluster(folder: Path):
    """A real dask scheduler + 2 single-threaded worker processes, on 127.0.0.1 only."""
    dask = Path(sys.executable).with_name("dask")
    cmd = [str(dask)] if dask.exists() else [sys.executable, "-m", "dask"]
    sched_file = folder / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    scheduler = subprocess.Popen(
        [*cmd, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
        + ["--scheduler-file", str(sched_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    deadline = time.time() + 60
    while not sched_file.exists() and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(0.2)
    address = json.loads(sched_file.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    workers = subprocess.Popen(
        [*cmd, "worker", address, "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1"]
        + ["--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)
        pids = set(client.run(os.getpid).values())
    return scheduler, workers, address, pids


def _stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_same_per_run_results_with_1_worker_2_workers_and_dask(tmp_path):
    study_file = write_study(tmp_path)
    outs = {}
    one = load_study(study_file, out=tmp_path / "one")
    outcome = run_study(one, Engine(1), progress=False, log=None)
    assert outcome.computed == 6 and outcome.failed == 0
    assert {r["worker"].rsplit(":", 1)[1] for r in outcome.records} == {str(os.getpid())}
    outs["one"] = outcome.records

    # two workers, through the command line (a process pool of 2)
    assert mc_main([str(study_file), "--workers", "2", "--out", str(tmp_path / "two")]) == 0
    two, _ = read_results(tmp_path / "two" / "results.jsonl")
    assert str(os.getpid()) not in {r["worker"].rsplit(":", 1)[1] for r in two}
    outs["two"] = two
    assert (tmp_path / "two" / "ecdf_location_error.png").stat().st_size > 0

    scheduler, workers, address, pids = _start_dask_cluster(tmp_path)
    try:
        code = mc_main(
            [str(study_file), "--scheduler", address, "--out", str(tmp_path / "dask"), "--quiet"]
        )
        assert code == 0
    finally:
        _stop(workers, scheduler)
    assert scheduler.poll() is not None and workers.poll() is not None  # stopped
    on_dask, _ = read_results(tmp_path / "dask" / "results.jsonl")
    assert {int(r["worker"].rsplit(":", 1)[1]) for r in on_dask} <= pids  # ran on the cluster
    outs["dask"] = on_dask

    reference = comparable(outs["one"])
    assert len(reference) == 6
    for name in ("one", "two", "dask"):  # every record names the code that computed it
        assert {r["code"] for r in outs[name]} == {code_version()}
    for name in ("two", "dask"):
        assert len(outs[name]) == 6
        assert comparable(outs[name]) == reference, name
    # and the cells really differ (the comparison is not between empty or constant records)
    errors = {v[3]["avg_location_error"] for v in reference.values()}
    assert len(errors) == 6
    assert all(v[3]["decisions"] == 2 * 3 for v in reference.values())


def _start_mc(study_file: Path, out: Path, workers: int, stderr) -> subprocess.Popen:
    """nbo-mc on ``study_file`` in its own process group (quiet, no plots)."""
    cmd = [sys.executable, "-c", "import sys; from nbo_casadi.cli import mc_main; "
           "sys.exit(mc_main(sys.argv[1:]))", str(study_file), "--workers", str(workers),
           "--quiet", "--no-plot", "--out", str(out)]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)


def test_killed_study_resumes_every_run_exactly_once_without_recomputing(tmp_path):
    study_file = write_study(tmp_path, runs=8, steps=4)
    out = tmp_path / "resume"
    results = out / "results.jsonl"
    proc = _start_mc(study_file, out, workers=1, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 90
        while time.time() < deadline:
            if results.exists() and len(lines(results)) >= 3:
                break
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL  # killed, not finished
    before = lines(results)
    assert 3 <= len(before) < 16
    # as if the kill had hit in the middle of writing the next line
    with open(results, "a") as f:
        f.write(before[-1][: len(before[-1]) // 2])

    study = load_study(study_file, out=out)
    outcome = run_study(study, Engine(1), progress=False, log=None)
    assert outcome.note is not None and "cut short" in outcome.note
    assert outcome.skipped == len(before)
    assert outcome.computed == 16 - len(before)  # only the missing runs were computed
    after = lines(results)
    assert after[: len(before)] == before  # finished runs untouched, not recomputed
    records = [json.loads(x) for x in after]
    keys = [(r["cell"], r["index"]) for r in records]
    assert len(keys) == 16 and len(set(keys)) == 16  # every run exactly once
    # a third pass has nothing to do
    again = run_study(study, Engine(1), progress=False, log=None)
    assert again.computed == 0 and again.skipped == 16 and lines(results) == after


def _children(pid: int) -> set[int]:
    """The live child processes of ``pid`` (Linux /proc)."""
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        text = (task / "children").read_text() if (task / "children").exists() else ""
        out.update(int(c) for c in text.split())
    return out


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    if not status.exists():
        return False
    state = next((x for x in status.read_text().splitlines() if x.startswith("State:")), "")
    return "Z" not in state.split()[1:2]  # a zombie has exited


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_sigterm_stops_a_pooled_study_and_its_workers(tmp_path):
    """SIGTERM to nbo-mc running on a process pool: the command reports the interruption
    and exits 1, its pool's workers exit with it, and the finished runs are kept."""
    study_file = write_study(tmp_path, runs=8, steps=4)
    out = tmp_path / "term"
    results = out / "results.jsonl"
    proc = _start_mc(study_file, out, workers=2, stderr=subprocess.PIPE)
    workers: set[int] = set()
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            workers |= _children(proc.pid)
            if results.exists() and len(lines(results)) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the study ended before it could be stopped"
        workers |= _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 1
    assert "interrupted" in err.decode()
    assert workers  # the pool had started
    deadline = time.time() + 30
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)]
    kept = lines(results)
    assert 2 <= len(kept) < 16 and all(json.loads(x)["index"] >= 0 for x in kept)


def test_bad_input_exits_2_with_a_message(tmp_path, capsys):
    study_file = write_study(tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"scenario: {TWO_UAV}\nruns: 2\ngird: {{policy: [nbo]}}\n")
    assert mc_main([str(bad)]) == EXIT_BAD_INPUT
    assert "'gird' is not a study key" in capsys.readouterr().err
    assert mc_main([str(tmp_path / "missing.yaml")]) == EXIT_BAD_INPUT
    assert mc_main([str(study_file), "--runs", "0"]) == EXIT_BAD_INPUT
    assert mc_main([str(study_file), "--set", "planner.horizn=2"]) == EXIT_BAD_INPUT
    assert "planner.horizn" in capsys.readouterr().err
    assert mc_main([str(study_file), "--dask", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert mc_main([]) == EXIT_BAD_INPUT
    assert mc_main(["--plot", str(tmp_path / "none.jsonl")]) == EXIT_BAD_INPUT
    with pytest.raises(SystemExit) as exc:  # argparse: unknown policy
        mc_main([str(study_file), "--policy", "telepathy"])
    assert exc.value.code == 2


def test_results_of_another_study_or_a_damaged_middle_line_are_refused(tmp_path, capsys):
    out = tmp_path / "o"
    args = [str(write_study(tmp_path, runs=1)), "--workers", "1", "--quiet", "--out", str(out)]
    assert mc_main([*args, "--no-plot"]) == EXIT_OK
    # same folder, different definition (seed): refused, nothing appended
    n = len(lines(out / "results.jsonl"))
    assert mc_main([*args, "--seed", "99"]) == EXIT_BAD_INPUT
    assert "different study definition" in capsys.readouterr().err
    assert len(lines(out / "results.jsonl")) == n
    # a second writer on the same results file is refused while the first holds it
    holder = ResultsLog(out / "results.jsonl")
    try:
        assert mc_main(args) == EXIT_BAD_INPUT
        assert "another nbo-mc" in capsys.readouterr().err
    finally:
        holder.close()
    # --plot on the file works and writes both CDFs
    assert mc_main(["--plot", str(out / "results.jsonl")]) == EXIT_OK
    assert (out / "ecdf_comm_cost.png").exists() and (out / "ecdf_location_error.png").exists()
    # a damaged line that is not the last one is not silently dropped
    text = lines(out / "results.jsonl")
    (out / "results.jsonl").write_text("\n".join(["{oops", *text]) + "\n")
    with pytest.raises(StudyError, match="line 1"):
        read_results(out / "results.jsonl")
    assert mc_main(args) == EXIT_BAD_INPUT


def test_run_time_counts_the_time_runs_were_in_progress_over_resumed_invocations():
    """Hand-made run records: two workers overlapping for 100 s, a 10 min stop, then one run
    of 30 s; a record without timing occupies its finish instant only."""
    from nbo_casadi.reproduction.cost import run_time

    def rec(finished, wall):
        return {"finished": f"2026-01-01T00:{finished}+00:00", "timing": {"wall_time": wall}}

    records = [
        rec("01:40", 100.0),  # 00:00:00-00:01:40
        rec("01:00", 50.0),  # 00:00:10-00:01:00, inside the first
        rec("02:10", 20.0),  # 00:01:50-00:02:10: a 10 s gap, the same stretch
        rec("12:40", 30.0),  # 00:12:10-00:12:40: after a 10 min stop, a second stretch
        {"finished": "2026-01-01T00:12:40+00:00", "timing": None},  # a failed run
    ]
    rt = run_time(records)
    assert rt["seconds"] == pytest.approx(130.0 + 30.0)
    assert rt["stretches"] == 2
    assert rt["first_start"] == "2026-01-01T00:00:00+00:00"
    assert rt["last_finish"] == "2026-01-01T00:12:40+00:00"
    assert run_time(records, break_s=5.0)["stretches"] == 3  # the 10 s gap now breaks too
    assert run_time([]) == {
        "seconds": 0.0,
        "stretches": 0,
        "first_start": None,
        "last_finish": None,
    }


def test_reproduce_paper_tool_writes_every_figure_and_a_verdict_per_claim(tmp_path):
    from nbo_casadi.reproduction import SENS_VERDICTS, TRADEOFF_BETAS, main

    out, small = tmp_path / "paper", tmp_path / "figures"
    argv = ["--out", str(out), "--runs-scale", "0.01", "--steps", "2", "--horizon", "2"]
    argv += ["--workers", "1", "--quiet", "--only", "trajectories,paper,tradeoff,sensitivity"]
    assert main([*argv, "--figures", str(small)]) == 0  # the network study: the next test
    summary = json.loads((out / "summary.json").read_text())
    for name in summary["figures"].values():
        assert (out / name).stat().st_size > 0
        assert 0 < (small / name).stat().st_size < 100_000  # the small copies stay small
    expected = {f"fig{n}" for n in range(1, 10)} | {"tradeoff_two_uav", "tradeoff_three_uav"}
    assert expected | {"beyond", "objectives"} <= set(summary["figures"])
    assert len(summary["claims"]) == 6
    for claim in summary["claims"]:
        assert claim["verdict"] and claim["numbers"]
    # the targets: PASS or FAIL with numbers, under both objectives where they apply
    assert len(summary["targets"]) == 6
    for target in summary["targets"]:
        assert target["status"] in ("PASS", "FAIL")
        assert target["by_objective"]["shipped"]["numbers"]
    assert sum("none" in t["by_objective"] for t in summary["targets"]) == 4
    fig9 = summary["targets"][-1]["by_objective"]["shipped"]["numbers"]
    assert isinstance(fig9["betas_satisfying"], list)
    # per beta, the shipped objective beside Eq. 6, on the same seeds
    rows = summary["objectives"]["nbo"]
    assert [(r["beta"], r["ectg"]) for r in rows] == [
        (b, e) for b in (1, 50, 100) for e in ("shipped", "none")
    ]
    assert all(r["runs"] == 2 and r["distance"] > 0 for r in rows)
    for scene in ("two_uav", "three_uav"):
        curve = summary["tradeoff"][scene]
        assert [p["beta"] for p in curve["nbo"]] == list(TRADEOFF_BETAS)
        assert set(curve["references"]) == {"greedy", "fixed", "centralized"}
    sens = summary["sensitivity"]["rows"]
    assert [r["variant"] for r in sens] == [
        "baseline",
        "process_noise",
        "comm_range",
        "speed_min",
        "far_start",
        "steps",
    ]
    assert all(set(r["verdicts"]) == set(SENS_VERDICTS) for r in sens)
    text = (out / "summary.md").read_text()
    assert "reduced-size pass" in text and "which verdicts move" in text
    assert summary["config"]["paper_size"] is False
    # every cell ran its runs (2 at this scale), none failed; the run-length variant is 2x
    for rows in summary["cells"].values():
        assert all(r["runs"] == 2 and r["failed"] == 0 for r in rows)
    assert "policy=greedy,steps=4" in {r["cell"] for r in summary["cells"]["paper_two_uav"]}
    # a second pass reuses everything
    assert main(argv) == 0
    again = json.loads((out / "summary.json").read_text())
    assert sum(again["runs_computed"].values()) == 0
    assert again["claims"] == summary["claims"] and again["targets"] == summary["targets"]
    # a subset: its cells are the same cells, so nothing is run again
    argv = argv[:-2]
    assert main([*argv, "--only", "tradeoff"]) == 0
    part = json.loads((out / "summary.json").read_text())
    assert sum(part["runs_computed"].values()) == 0
    assert set(part["figures"]) == {"tradeoff_two_uav", "tradeoff_three_uav"}
    assert part["claims"] == [] and [t["target"][:5] for t in part["targets"]] == ["Fig 9"]
    assert main([*argv, "--only", "paper,nonsense"]) == 2
    assert main([*argv, "--only", "tradeoff", "--tradeoff-runs", "1"]) == 2


def test_network_study_writes_its_figures_and_paired_numbers(tmp_path, monkeypatch):
    """The delayed and lost messages study end to end, on a smaller grid (d in {0, 2}, p in
    {0, 0.5}, the d = 2 trade-off at two betas): its cells run with their network keys, and
    the summary has every policy's row, the awareness and reference comparisons and both
    trade-off curves, and the figures exist."""
    from nbo_casadi.reproduction import main
    from nbo_casadi.reproduction import network_study as ns

    monkeypatch.setattr(ns, "NETWORK_DELAYS", (0, 2))
    monkeypatch.setattr(ns, "NETWORK_LOSSES", (0.0, 0.5))
    monkeypatch.setattr(ns, "TRADEOFF_BETAS", (1, 50))
    from nbo_casadi.reproduction.summary import RECORD_BEGIN, RECORD_END

    out = tmp_path / "net"
    doc = tmp_path / "reproduction.md"  # a record of an earlier pass, between prose
    doc.write_text(f"# Doc\n\nprose\n\n{RECORD_BEGIN}\nold pass\n{RECORD_END}\n\n## After\n")
    argv = ["--out", str(out), "--runs-scale", "0.01", "--steps", "4", "--horizon", "2"]
    argv += ["--record", str(doc)]
    assert main([*argv, "--workers", "1", "--quiet", "--only", "network"]) == 0
    text = doc.read_text()
    assert "old pass" not in text and text.count(RECORD_BEGIN) == 1
    assert text.startswith("# Doc\n\nprose\n") and text.endswith("## After\n")
    assert (
        "Wall time of the last recorded invocation" in text
        and "Run time of these results" in text
        and "--only network" in text
    )
    summary = json.loads((out / "summary.json").read_text())
    net = summary["network"]
    assert net["runs"] == 2 and set(net["scenes"]) == {"two_uav", "three_uav"}
    for scene, res in net["scenes"].items():
        keys = {(r["policy"], r["delay"], r["loss"]) for r in res["grid"]}
        assert keys == {(p, d, x) for p in ns.POLICIES for d in (0, 2) for x in (0.0, 0.5)}
        assert all(r["runs"] == 2 and r["error"] > 0 for r in res["grid"])
        assert [(a["delay"], a["loss"]) for a in res["awareness"]] == [(0, 0.5), (2, 0.0), (2, 0.5)]
        assert all(a["error"]["runs"] == 2 for a in res["awareness"])
        assert len(res["versus"]) == 8  # aware nbo against fixed and greedy in every cell
        curves = res["tradeoff"]["curves"]
        assert set(curves) == {"d=0", "d=2 aware", "d=2 unaware"}
        assert all([p["beta"] for p in c] == [1, 50] for c in curves.values())
        assert (out / f"network_{scene}.png").stat().st_size > 0
        assert (out / f"network_tradeoff_{scene}.png").stat().st_size > 0
    # the runs really had late and lost messages: the lossy cells count their losses
    records = [json.loads(line) for line in (out / "two_uav" / "results.jsonl").open()]
    lossy = [r for r in records if r["overrides"].get("network.loss_probability") == 0.5]
    assert lossy and sum(r["metrics"].get("messages_lost", 0) for r in lossy) > 0
    late = [r for r in records if r["overrides"].get("network.delay_steps") == 2]
    assert late and all(r["status"] == "ok" for r in late)
    assert "## Delayed and lost messages" in (out / "summary.md").read_text()


def test_objective_study_writes_fronts_matched_levels_and_figures(tmp_path, monkeypatch):
    """The objective study end to end on a smaller grid (two objectives, two betas, two_uav at
    its run length and at 3x): the 3x cells run three times as many steps, every panel has
    both fronts and the matched-comm table, and the figures exist."""
    from nbo_casadi.reproduction import main
    from nbo_casadi.reproduction import objective_study as os_

    fronts = {k: os_.OBJECTIVE_FRONTS[k] for k in ("Eq. 6 (no cost-to-go)", os_.SHIPPED)}
    monkeypatch.setattr(os_, "OBJECTIVE_FRONTS", fronts)
    monkeypatch.setattr(os_, "FRONT_BETAS", (1, 50))
    monkeypatch.setattr(os_, "OBJECTIVE_SCENES", (("two_uav", 1), ("two_uav", 3)))
    out = tmp_path / "obj"
    argv = ["--out", str(out), "--runs-scale", "0.01", "--steps", "3", "--horizon", "2"]
    assert main([*argv, "--workers", "1", "--quiet", "--only", "objectives"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    res = summary["objective_fronts"]
    assert res["runs"] == 2 and [p["steps"] for p in res["panels"]] == [3, 9]
    for panel in res["panels"]:
        assert set(panel["fronts"]) == set(fronts)
        assert all([p["beta"] for p in c] == [1, 50] for c in panel["fronts"].values())
        assert set(panel["matched"]) == set(fronts)
        for m in panel["matched"][os_.SHIPPED]:
            assert m["difference"] is None  # the reference has no difference to itself (NaN)
        lo, hi = (
            min(r[0] for r in panel["reach"].values()),
            max(r[1] for r in panel["reach"].values()),
        )
        assert panel["levels"][0] == pytest.approx(lo) and panel["levels"][-1] == pytest.approx(hi)
        assert set(panel["separated"]) == set(panel["same_beta"]) == {"Eq. 6 (no cost-to-go)"}
        assert [d["beta"] for d in panel["same_beta"]["Eq. 6 (no cost-to-go)"]] == [1, 50]
        assert (out / f"fronts_two_uav_{panel['steps']}.png").stat().st_size > 0
    records = [json.loads(line) for line in (out / "two_uav" / "results.jsonl").open()]
    assert {(r["overrides"].get("steps"), r["metrics"]["steps"]) for r in records} == {
        (None, 3),
        (9, 9),
    }
    (target,) = summary["targets"]  # the decision's target: the default beta, every panel
    assert target["target"].startswith("objectives:") and target["status"] in ("PASS", "FAIL")
    text = (out / "summary.md").read_text()
    assert "## Objectives on the error-comm front" in text and "At the same beta" in text


def test_budget_study_compares_budgets_with_the_fixed_beta_front(tmp_path, monkeypatch):
    """The comm-budget study end to end on a smaller grid (two budgets, a two-beta front,
    two_uav at its run length): each budget's row has its comm per agent, ratio, share
    within 10 % and its difference to the front, and the cells ran with the budget key."""
    from nbo_casadi.reproduction import budget_study as bs
    from nbo_casadi.reproduction import main

    monkeypatch.setattr(bs, "COMM_BUDGETS", (0.5, 2.0))
    monkeypatch.setattr(bs, "FRONT_BETAS", (1, 200))
    monkeypatch.setattr(bs, "BUDGET_SCENES", (("two_uav", 1),))
    out = tmp_path / "budget"
    argv = ["--out", str(out), "--runs-scale", "0.01", "--steps", "4", "--horizon", "2"]
    assert main([*argv, "--workers", "1", "--quiet", "--only", "budget"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (panel,) = summary["comm_budget"]["panels"]
    assert panel["scene"] == "two_uav" and panel["steps"] == 4 and panel["n_uavs"] == 2
    assert [r["budget"] for r in panel["budgets"]] == [0.5, 2.0]
    for r in panel["budgets"]:
        assert r["runs"] == 2 and r["comm_per_agent"] >= 0
        assert r["ratio"] == pytest.approx(r["comm_per_agent"] / r["budget"])
        assert 0.0 <= r["share_within"] <= 1.0
    records = [json.loads(line) for line in (out / "two_uav" / "results.jsonl").open()]
    budgets = {r["overrides"].get("planner.comm_budget") for r in records}
    assert budgets == {None, 0.5, 2.0}
    assert (out / "budget.png").stat().st_size > 0
    assert "## A comm budget instead of beta" in (out / "summary.md").read_text()


def test_fig9_study_runs_its_cells_and_states_a_window_verdict(tmp_path):
    from nbo_casadi.reproduction import main
    from nbo_casadi.reproduction.fig9_study import FIG9_BETAS

    out = tmp_path / "fig9"
    argv = ["--out", str(out), "--runs-scale", "0.01", "--steps", "2", "--horizon", "2"]
    assert main([*argv, "--workers", "1", "--quiet", "--only", "fig9"]) == 0
    res = json.loads((out / "summary.json").read_text())["fig9_window"]
    assert [r["beta"] for r in res["rows"]] == list(FIG9_BETAS)
    assert all(r["comm"]["runs"] == r["error"]["runs"] == 2 for r in res["rows"])
    assert res["window"] in ("yes", "no", "undecided")
    assert "## Fig 9, settled" in (out / "summary.md").read_text()


def test_reproduce_paper_run_counts_scale_the_papers_and_take_ours_outright():
    from nbo_casadi.reproduction import PAPER, cell_key, nbo, plan_cells, run_counts

    n = run_counts(0.5, 7, None)
    assert (n["runs_beta"], n["runs_greedy"], n["runs_tradeoff"], n["runs_sens"]) == (
        25,
        100,
        7,
        10,
    )
    plan = plan_cells(("paper", "tradeoff"), n, 40)
    two = plan["two_uav"]
    assert two[cell_key(nbo(0))].runs == 7  # a trade-off-only point
    assert two[cell_key(nbo(50))].runs == 25  # shared with the paper study: the larger
    assert two[cell_key(nbo(1))].runs == 100  # Fig 8's 200 x 0.5
    assert two[cell_key(nbo(0))].full_runs == PAPER["runs_tradeoff"]


def test_failed_runs_are_kept_and_rerun_only_with_retry_failed(tmp_path, monkeypatch):
    import nbo_casadi.simulation as simulation

    study = load_study(write_study(tmp_path, runs=2, steps=2), out=tmp_path / "retry")
    original = simulation.run
    doomed = study.tasks()[1].seed

    def flaky(scenario, seed=None, **kw):
        if seed == doomed:
            raise RuntimeError("injected solver fault")
        return original(scenario, seed=seed, **kw)

    monkeypatch.setattr(simulation, "run", flaky)
    first = run_study(study, Engine(1), progress=False, log=None)
    failed = [r for r in first.records if r["status"] != "ok"]
    n_doomed = sum(t.seed == doomed for t in study.tasks())  # run 1 of every cell
    assert len(failed) == n_doomed == 2
    assert all("injected solver fault" in r["error"] for r in failed)
    monkeypatch.setattr(simulation, "run", original)
    again = run_study(study, Engine(1), progress=False, log=None)
    assert again.computed == 0  # a failure is a result: not silently recomputed
    retried = run_study(study, Engine(1), progress=False, log=None, retry_failed=True)
    assert retried.computed == n_doomed and all(r["status"] == "ok" for r in retried.records)
    assert len(lines(study.results_path)) == len(study.tasks()) + n_doomed  # failures kept
    final = run_study(study, Engine(1), progress=False, log=None, retry_failed=True)
    assert final.computed == 0
    records, _ = read_results(study.results_path)
    rows = summarize_cells(records)  # the retried runs count once, as their latest record
    assert sum(r["runs"] for r in rows) == len(study.tasks())
    assert sum(r["failed"] for r in rows) == 0


def test_paired_differences_subtract_the_baseline_run_by_run(tmp_path, capsys):
    from nbo_casadi.montecarlo import group_by_cell, paired_differences, plot_results

    def rec(cell, index, err, status="ok"):
        return {
            "cell": cell,
            "index": index,
            "status": status,
            "metrics": {"avg_location_error": err},
        }

    records = [
        rec("greedy", 0, 10.0),
        rec("greedy", 1, 20.0),
        rec("greedy", 2, 30.0),
        rec("nbo", 0, 4.0),
        rec("nbo", 1, 5.0),
        rec("nbo", 2, 0.0, status="error"),
        rec("fixed", 2, 31.0),
    ]
    cells = group_by_cell(records)
    diffs = paired_differences(cells, "avg_location_error", "greedy")
    np.testing.assert_array_equal(diffs["nbo"], [-6.0, -15.0])  # run 2 failed: not paired
    np.testing.assert_array_equal(diffs["fixed"], [1.0])
    with pytest.raises(ValueError, match="baseline cell 'centralized'"):
        paired_differences(cells, "avg_location_error", "centralized")
    paths = plot_results(records, tmp_path, baseline="greedy")
    assert (tmp_path / "paired_location_error.png") in paths
    assert (tmp_path / "paired_location_error.png").stat().st_size > 10_000
