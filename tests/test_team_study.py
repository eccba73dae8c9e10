"""tools/team_study.py: its table from a hand-made results file, paired by run index."""

import json

import pytest

from .conftest import load_tool


def _record(policy, index, error, comm, least, closer=0, finished=True, study="team_32_mc"):
    return {
        "cell": f"policy={policy}",
        "index": index,
        "seed": 100 + index,  # paired: run i of both cells
        "fingerprint": policy,
        "status": "ok" if finished else "failed",
        "study": study,
        "metrics": {
            "avg_location_error": error,
            "avg_comm_cost": comm,
            "min_uav_distance": least,
            "separation_violations": closer,
        },
        "timing": {"decision_time_median_warm": 0.1 * (index + 1), "decision_time_p95_warm": 0.5},
    }


def _write(folder, records):
    folder.mkdir()
    (folder / "results.jsonl").write_text("\n".join(json.dumps(r) for r in records) + "\n")
    return folder


def test_rows_pair_by_run_index_across_folders_and_skip_unfinished_runs(tmp_path):
    tool = load_tool("team_study")
    main = _write(tmp_path / "t32", [
        _record("nbo", 0, 10.0, 2.0, 40.0),
        _record("nbo", 1, 14.0, 4.0, 30.0, closer=1),
        _record("nbo", 2, 99.0, 9.0, 1.0, finished=False),  # not counted, not paired
        _record("greedy", 0, 16.0, 0.0, 50.0),
        _record("greedy", 1, 18.0, 0.0, 35.0),
        _record("greedy", 2, 20.0, 0.0, 33.0),
        _record("nbo", 0, 5.0, 1.0, 60.0, study="team_16_mc"),
        _record("greedy", 0, 8.0, 0.0, 60.0, study="team_16_mc"),
    ])  # fmt: skip
    fixed = _write(tmp_path / "t32_fixed", [
        _record("fixed", 0, 11.0, 3.0, 45.0),
        _record("fixed", 1, 17.0, 6.0, 44.0),
        _record("fixed", 2, 13.0, 5.0, 43.0),
    ])  # fmt: skip
    rows = tool.study_rows([main, fixed])
    assert [(r["n"], r["policy"]) for r in rows] == [
        (16, "nbo"), (16, "greedy"), (32, "nbo"), (32, "greedy"), (32, "fixed"),
    ]  # fmt: skip
    _, _, nbo, greedy, fx = rows
    assert (nbo["runs"], greedy["runs"], fx["runs"]) == (2, 3, 3)
    assert nbo["error"] == pytest.approx(12.0) and nbo["error_sem"] == pytest.approx(2.0)
    assert greedy["error"] == pytest.approx(18.0)
    # nbo - greedy paired on runs 0 and 1: -6 and -4; nbo - fixed: -1 and -3
    assert greedy["paired_runs"] == 2 and "error_paired" not in nbo
    assert greedy["error_paired"] == pytest.approx(-5.0)
    assert greedy["error_paired_sem"] == pytest.approx(1.0)
    assert greedy["comm_paired"] == pytest.approx(3.0)
    assert fx["error_paired"] == pytest.approx(-2.0) and fx["comm_paired"] == pytest.approx(-1.5)
    assert (nbo["least_distance"], nbo["closer_steps"]) == (30.0, 1)
    assert nbo["time_median_ms"] == pytest.approx(150.0) and nbo["time_p95_ms"] == 500.0
    table = tool.markdown([nbo, greedy])
    assert "| 32 | nbo, shared plans | 2 | 12.0 (2.0) |  |" in table
    assert "| 32 | greedy | 3 | 18.0 (1.2) | -5.0 +- 1.0 |" in table


def test_a_study_without_one_policy_is_refused(tmp_path):
    tool = load_tool("team_study")
    folder = _write(tmp_path / "t", [_record("nbo", 0, 1.0, 1.0, 1.0)])
    with pytest.raises(SystemExit, match="N = 32: no finished run of policy greedy"):
        tool.study_rows([folder])
