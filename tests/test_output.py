"""Output safety and byte determinism of nbo-solve: another scenario's results are not
overwritten without --force, a folder has one writer, files are written atomically (a
SIGKILL never leaves half a JSON file), and the same scenario and seed give byte-identical
results.json up to its timing section, whatever NBO_WORKERS says."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from nbo_casadi.cli import EXIT_BAD_INPUT, EXIT_OK, solve_main
from nbo_casadi.results import TIMING_SECTION, OutputLock

from .conftest import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]


def scene(tmp_path: Path, name: str, **planner) -> Path:
    data = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())
    data["name"] = name
    data["planner"].update({"horizon": 2, "history": 0, **planner})
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_another_scenarios_results_are_kept_unless_force(tmp_path, capsys):
    out = tmp_path / "o"
    a, b = scene(tmp_path, "alpha"), scene(tmp_path, "bravo")
    assert solve_main([str(a), "--quiet", "--steps", "1", "--out", str(out)]) == EXIT_OK
    # the same scenario again: its own results, overwritten
    assert solve_main([str(a), "--quiet", "--steps", "1", "--out", str(out)]) == EXIT_OK
    before = (out / "results.json").read_bytes()
    # another scenario: refused, nothing touched
    assert solve_main([str(b), "--quiet", "--steps", "1", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "'alpha'" in err and "'bravo'" in err and "--force" in err, err
    assert (out / "results.json").read_bytes() == before
    # --force overwrites
    assert solve_main([str(b), "--quiet", "--steps", "1", "--out", str(out), "--force"]) == 0
    assert json.loads((out / "results.json").read_text())["scenario"]["name"] == "bravo"
    # a results.json that nbo-solve did not write is not silently replaced either
    (out / "results.json").write_text('{"something": "else"}\n')
    assert solve_main([str(b), "--quiet", "--steps", "1", "--out", str(out)]) == EXIT_BAD_INPUT
    assert "not nbo-solve results" in capsys.readouterr().err


HOLD = textwrap.dedent(
    """
    import sys, time
    from nbo_casadi.results import OutputLock
    with OutputLock(sys.argv[1], "nbo-solve"):
        print("locked", flush=True)
        time.sleep(60)
    """
)


def test_a_folder_being_written_by_another_process_is_refused(tmp_path, capsys):
    out = tmp_path / "busy"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        code = solve_main([str(scene(tmp_path, "alpha")), "--quiet", "--out", str(out)])
        assert code == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert f"is in use by nbo-solve (pid {holder.pid}" in err, err
    finally:
        holder.kill()
        holder.wait()
    # the lock dies with its holder, SIGKILL included
    assert solve_main([str(scene(tmp_path, "alpha")), "--quiet", "--steps", "1", "--out",
                       str(out)]) == EXIT_OK  # fmt: skip


SLOW_WRITE = textwrap.dedent(
    """
    import sys, time
    from nbo_casadi.results import write_results
    from nbo_casadi.scenario import load_scenario

    class Result:  # a run whose steps come slowly: killed while results.json is written
        scenario = load_scenario(sys.argv[1])
        seed, policy, error, wall_time = 1, "nbo", None, 0.0
        metrics = {"steps": 1000}

        @property
        def steps(self):
            for k in range(1000):
                if k == 20:  # past the first write buffers
                    print("writing", flush=True)
                time.sleep(0.01)
                yield {"step": k, "decisions": [{"seconds": 0.1, "control": [0.5] * 200}]}

    write_results(Result(), sys.argv[2])
    """
)


def test_sigkill_mid_write_leaves_the_previous_file_whole(tmp_path):
    path = tmp_path / "results.json"
    path.write_text('{"previous": "complete"}\n')
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_WRITE, str(SCENARIOS / "two_uav.yaml"), str(path)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "writing"
    time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert json.loads(path.read_text()) == {"previous": "complete"}
    partial = [p for p in tmp_path.iterdir() if p.name.startswith(".results.json.")]
    assert partial and partial[0].stat().st_size > 0  # the half-written text went elsewhere


SOLVE = "import sys; from nbo_casadi.cli import solve_main; sys.exit(solve_main(sys.argv[1:]))"


def test_nbo_solve_killed_mid_run_leaves_the_previous_results_whole(tmp_path):
    path = scene(tmp_path, "alpha")
    out = tmp_path / "o"
    args = [str(path), "--quiet", "--policy", "greedy", "--out", str(out)]
    assert subprocess.run([sys.executable, "-c", SOLVE, *args, "--steps", "5"]).returncode == 0
    before = (out / "results.json").read_bytes()
    steps_log = out / ".steps.jsonl"  # the streamed log of a run in progress
    assert not steps_log.exists()
    lock = out / OutputLock.NAME

    def started(moment, pid):
        """The sign that the child is at ``moment``: starting, the folder's lock file names
        it (it holds the folder it writes into); mid-run, its first steps are on disk."""
        if moment == "mid-run":
            return steps_log.exists() and steps_log.stat().st_size > 0
        try:
            return json.loads(lock.read_text())["pid"] == pid
        except (OSError, ValueError, KeyError):
            return False

    for moment in ("starting", "mid-run"):
        proc = subprocess.Popen([sys.executable, "-c", SOLVE, *args, "--steps", "300"])
        deadline = time.monotonic() + 120  # generous: a bound on a hang, not a timing check
        while not started(moment, proc.pid):
            assert proc.poll() is None, f"the run ended before it was killed {moment}"
            assert time.monotonic() < deadline, f"no sign of the run {moment} in 120 s"
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before it was killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert (out / "results.json").read_bytes() == before, moment
    assert subprocess.run([sys.executable, "-c", SOLVE, *args, "--steps", "5"]).returncode == 0
    assert len(json.loads((out / "results.json").read_text())["steps"]) == 5


def _deterministic_part(path: Path) -> bytes:
    data = path.read_bytes()
    cut = data.index(f'\n "{TIMING_SECTION}": '.encode())
    return data[:cut]


@pytest.mark.parametrize("policy", ["nbo"])
def test_same_scenario_and_seed_give_byte_identical_results(tmp_path, policy):
    """Three processes (so three hash seeds): twice serial, once with NBO_WORKERS=2."""
    path = scene(tmp_path, "alpha", history=1, search="fast")
    outs = {}
    for label, workers in (("a", None), ("b", None), ("parallel", "2")):
        env = {k: v for k, v in os.environ.items() if k != "NBO_WORKERS"}
        if workers:
            env["NBO_WORKERS"] = workers
        out = tmp_path / label
        cmd = [sys.executable, "-c", SOLVE, str(path), "--quiet", "--steps", "4", "--seed", "5"]
        proc = subprocess.run(
            [*cmd, "--policy", policy, "--out", str(out)], env=env, capture_output=True, text=True
        )
        assert proc.returncode == 0, proc.stderr
        outs[label] = out / "results.json"
    reference = _deterministic_part(outs["a"])
    assert _deterministic_part(outs["b"]) == reference
    assert _deterministic_part(outs["parallel"]) == reference
    # the wall-clock fields are all in the timing section, and only they are
    data = json.loads(outs["a"].read_text())
    assert list(data) == ["scenario", "seed", "policy", "metrics", "error", "steps", "timing"]
    assert set(data["timing"]) == {
        "wall_time",
        "decision_time_median",
        "decision_time_p95",
        "decision_time_median_warm",
        "decision_time_p95_warm",
        "decision_seconds",
    }
    assert not {"decision_time_median", "decision_time_p95", "wall_time"} & set(data["metrics"])
    assert all("seconds" not in d for s in data["steps"] for d in s["decisions"])
    assert [len(x) for x in data["timing"]["decision_seconds"]] == [2] * 4
    assert sum(len(s["messages"]) for s in data["steps"]) > 0  # the run did communicate


def test_a_run_stopped_early_writes_its_completed_steps(tmp_path, capsys, crash_at_step):
    crash_at_step(3)
    out = tmp_path / "o"
    args = [str(scene(tmp_path, "alpha")), "--quiet", "--policy", "greedy", "--out", str(out)]
    assert solve_main(args) == 1
    assert "injected" in capsys.readouterr().err
    data = json.loads((out / "results.json").read_text())
    assert len(data["steps"]) == 2 and "injected" in data["error"]
    assert not (out / ".steps.jsonl").exists()  # the streamed log is removed
