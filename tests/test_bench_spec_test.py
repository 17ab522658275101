"""bench/spec_test.py runs spec-test in a fresh process and reports its time (measured there,
never asserted here)."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT


def test_spec_test_bench_reports_its_time(tmp_path):
    out = tmp_path / "spec_test.json"
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "spec_test.py"), "--examples", "3", "--reps", "1",
                           "--out", str(out)], capture_output=True, text=True, check=True)
    results = json.loads(out.read_text())
    assert results["median_s"] > 0 and len(results["runs"]) == 13  # spec/: a_1 and the conveyor agent a_2
    assert all(r["passed"] and r["examples"] == 3 for r in results["runs"])
    assert "target < 120 s" in done.stdout
