"""tools/team_study.py: its table from a hand-made results file, paired by run index."""

import json

import pytest

from .conftest import load_tool


def _record(policy, index, error, comm, least, closer=0, finished=True):
    return {
        "cell": f"policy={policy}",
        "index": index,
        "seed": 100 + index,  # paired: run i of both cells
        "fingerprint": policy,
        "status": "ok" if finished else "failed",
        "study": "team_32_mc",
        "metrics": {
            "avg_location_error": error,
            "avg_comm_cost": comm,
            "min_uav_distance": least,
            "separation_violations": closer,
        },
        "timing": {"decision_time_median_warm": 0.1 * (index + 1), "decision_time_p95_warm": 0.5},
    }


def test_rows_pair_by_run_index_and_skip_unfinished_runs(tmp_path):
    tool = load_tool("team_study")
    records = [
        _record("nbo", 0, 10.0, 2.0, 40.0),
        _record("nbo", 1, 14.0, 4.0, 30.0, closer=1),
        _record("nbo", 2, 99.0, 9.0, 1.0, finished=False),  # not counted, not paired
        _record("greedy", 0, 16.0, 0.0, 50.0),
        _record("greedy", 1, 18.0, 0.0, 35.0),
        _record("greedy", 2, 20.0, 0.0, 33.0),
    ]
    (tmp_path / "results.jsonl").write_text("\n".join(json.dumps(r) for r in records) + "\n")
    nbo, greedy = tool.study_rows(tmp_path)
    assert (nbo["n"], nbo["policy"], nbo["runs"], greedy["runs"]) == (32, "nbo", 2, 3)
    assert nbo["error"] == pytest.approx(12.0) and nbo["error_sem"] == pytest.approx(2.0)
    assert greedy["error"] == pytest.approx(18.0)
    # paired on runs 0 and 1: differences -6 and -4
    assert nbo["paired_runs"] == 2
    assert nbo["error_paired"] == pytest.approx(-5.0)
    assert nbo["error_paired_sem"] == pytest.approx(1.0)
    assert nbo["comm_paired"] == pytest.approx(3.0)
    assert (nbo["least_distance"], nbo["closer_steps"]) == (30.0, 1)
    assert nbo["time_median_ms"] == pytest.approx(150.0) and nbo["time_p95_ms"] == 500.0
    assert "| 32 | nbo, shared plans | 2 | 12.0 (2.0) | -5.0 +- 1.0 |" in tool.markdown([nbo])


def test_a_study_without_one_policy_is_refused(tmp_path):
    tool = load_tool("team_study")
    (tmp_path / "results.jsonl").write_text(json.dumps(_record("nbo", 0, 1.0, 1.0, 1.0)) + "\n")
    with pytest.raises(SystemExit, match="no finished run of policy greedy"):
        tool.study_rows(tmp_path)
