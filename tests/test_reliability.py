"""A reduced run of ``python -m tools.reliability``: kills at 3 random moments, the three kinds of
damaged chunk, 3 concurrent runs in one directory, and the writes outside the run directories."""

from __future__ import annotations

import json

import pytest

from tools import reliability


@pytest.mark.slow
def test_kills_damage_and_concurrency_leave_equal_results_and_nothing_outside(tmp_path):
    out = tmp_path / "reliability.json"
    assert reliability.main(["--kills", "3", "--runs", "3", "--seed", "1", "--out", str(out),
                             "--root", str(tmp_path / "root")]) == 0
    fig = json.loads(out.read_text())
    assert fig["kills"]["reruns_complete_and_bitwise_equal"] == 3
    assert all(r["equal"] and not r["tracebacks"] for r in fig["kills"]["runs"])
    assert fig["corruption"]["recovered"] == 3
    c = fig["concurrency"]
    assert c["equal"] and c["ran"] == 1 and c["refused"] + c["skipped_complete"] == 2 and not c["error_txt"]
    assert fig["writes"]["outside_run_dirs"] == [] and fig["writes"]["sweep_jobs_inside"]
    assert fig["writes"]["files_written"] > 0
