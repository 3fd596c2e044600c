"""`smartposer evaluate --data DIR` as a user with their own recordings meets it: the figures carry the
source the user names (never "simulated wearers" unless it is so), a table per recording beside the pooled
one, and every file lands in --out (nothing in the current folder)."""

from __future__ import annotations

import json

import pytest

from smartposer.training.data import write_simulated
from smartposer.validation.accuracy import run_evaluation

pytestmark = [pytest.mark.slow]


def test_evaluate_on_a_data_folder_labels_its_source_and_writes_only_into_out(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    paths, _, _ = write_simulated(tmp_path / "recs", wearers=2, seconds=30.0, seed=5, log=lambda _s: None)
    run = run_evaluation(data=tmp_path / "recs", out=tmp_path / "out", source="real")
    head = run.report.splitlines()[:2]
    assert "real sensors" in head[1] and "simulated wearers" not in run.report, head
    table = run.report.split("per recording", 1)[1].splitlines()
    rows = [ln.split() for ln in table[2 : table.index(next(ln for ln in table if ln.startswith("constant pose")))]]
    by_clip = run.report.split("by clip (elbow+wrist, cm)", 1)[1].splitlines()[1:]
    assert [r.split()[0] for r in by_clip] == ["sim"]  # recording ids less the seed: one source, no pooled row
    assert len(paths) == 2 and sorted(r[0] for r in rows) == ["sim-5", "sim-6"], table[:5]  # the two wearers' ids
    uwb = next(ln for ln in run.report.splitlines() if ln.startswith("UWB distance"))
    assert "median" in uwb and "mean abs error" in uwb
    assert run.json_path == tmp_path / "out" / "evaluation.json"
    summary = json.loads(run.json_path.read_text())
    assert summary["source"] == "real sensors" and len(summary["full"]["per_recording"]) == 2
    assert summary["full"]["all"]["uwb raw median"] > 0 and summary["uwb_gain"] is not None
    assert all(p.parent == tmp_path / "out" and p.stat().st_size > 1000 for p in run.plots)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "recs"]
