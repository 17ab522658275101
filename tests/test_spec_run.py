"""spec-run end to end: outputs, exit codes, errors without tracebacks."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from easpec.harness.cli import main
from easpec.harness.outputs import read_trace


def test_run_writes_metrics_trace_and_figures(tmp_path, in_root):
    out = tmp_path / "run"
    code = main(["spec/", "--behaviour", "pb_eol_sac", "--duration", "1.5", "--settle", "0.5",
                 "--out", str(out), "--quiet", "--record", "c_1.^r_x c_{1,1}", "--debug"])
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("behaviour", "duration_s", "rms_error_m", "max_error_m", "final_error_m", "realtime_factor",
                "control_steps", "frames", "target_lost_frames"):
        assert key in m
    assert m["behaviour"] == "pb_eol_sac" and abs(m["duration_s"] - 1.5) < 1e-6
    assert m["control_steps"] == 750  # c_1 every 2 ms (phase 1 ms) over 1.5 s
    trace = read_trace(out / "trace.npz")
    n = len(trace["time"])
    assert n == 150 and trace["ball"].shape == (n, 3) and trace["gripper"].shape == (n, 3)
    assert trace["record/c_1.^r_x c_{1,1}"].shape == (n, 3)
    assert np.isfinite(trace["record/c_1.^r_x c_{1,1}"][-1]).all()
    assert (out / "tracking.png").stat().st_size > 10_000
    assert (out / "cameras.png").exists()


def test_unknown_behaviour_is_a_usage_error(in_root, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["spec/", "--behaviour", "dance", "--quiet"])
    assert exc.value.code == 2
    assert "choose one of: position, pb_eol_sac, pb_eol_sac_predictive, pb_eol_eih_predictive, pb_eol_eih" in capsys.readouterr().err


def test_a_spec_with_errors_gives_diagnostics_not_a_traceback(tmp_path, in_root):
    bad = tmp_path / "bad.spec"
    bad.write_text((ROOT / "spec/a1.spec").read_text().replace("^c c_1^i.^E_O T_d^{-1}", "^c c_1^i.^E_O T_d"))
    out = subprocess.run([sys.executable, "-m", "easpec.harness.cli", str(bad), "--behaviour", "pb_eol_eih"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 1
    assert "[frame]" in out.stdout and "Traceback" not in out.stdout + out.stderr


def test_help_lists_outputs_and_examples():
    out = subprocess.run([sys.executable, "-m", "easpec.harness.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "tracking.png" in out.stdout and "examples:" in out.stdout


def test_metrics_json_is_strict_json_and_says_which_figures_were_not_finite(tmp_path):
    """RFC 8259 has no NaN: a figure that is not finite is null, and metrics.json lists where."""
    import json

    import numpy as np

    from easpec.harness.outputs import write_metrics

    path = tmp_path / "metrics.json"
    found = write_metrics(path, {"rms_error_m": float("nan"), "ok": 1.5, "per": {"a": [1.0, np.inf]},
                                 "n": np.int64(3)})
    assert found == ["rms_error_m", "per.a[1]"]

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    data = json.loads(path.read_text(), parse_constant=refuse)
    assert data == {"rms_error_m": None, "ok": 1.5, "per": {"a": [1.0, None]}, "n": 3,
                    "non_finite_figures": ["rms_error_m", "per.a[1]"]}
