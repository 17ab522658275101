"""README.md against what it describes, so that none of it goes stale: its spec excerpt is in the
spec, its links lead to files, the suite duration it quotes is the one scripts/test.sh says, its
length stays a README's, and its performance table names figures the benchmark measures."""
from __future__ import annotations

import re

from conftest import ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8")


def _spaces(text: str) -> str:
    return " ".join(text.split())


def test_the_spec_excerpt_is_in_the_spec():
    """Each line of the excerpt is a line of spec/a1.spec (an abridged one: up to its "...")."""
    excerpt = README.split("```\n", 2)[1]
    spec = _spaces((ROOT / "spec" / "a1.spec").read_text(encoding="utf-8"))
    lines = [ln.split("%")[0] for ln in excerpt.splitlines() if ln.strip() and ln.strip() != "}"]
    assert len(lines) >= 4
    for line in lines:
        quoted = _spaces(line.split("...")[0].rstrip(", "))
        assert quoted in spec, f"README quotes a line that is not in spec/a1.spec: {quoted!r}"


def test_every_link_leads_to_a_file():
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if "://" in target:
            continue
        assert (ROOT / target).exists(), f"README links to {target}, which is not there"


def test_the_suite_duration_is_the_one_the_test_script_says():
    said = re.search(r"test suite \(~(\d+) min", README)
    script = re.search(r"about (\d+) minutes", (ROOT / "scripts" / "test.sh").read_text(encoding="utf-8"))
    assert said and script and said.group(1) == script.group(1)


def test_it_stays_short():
    assert len(README.splitlines()) <= 150


def test_the_performance_figures_are_those_the_benchmark_measures():
    """Each row of the performance table names a figure bench/ reports (so a figure is taken, not
    remembered), and says whether its target is met."""
    section = README.split("## Performance", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert rows
    bench = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "bench").glob("*.py"))
    for row in rows:
        assert re.search(r"met|missed", row), f"a performance row without its verdict: {row}"
    for measure in ("real-time factor", "by hand", "control step", "--native", "--processes"):
        assert measure in section, measure
        assert measure.strip("-") in bench, f"bench/ does not measure {measure!r}"


def test_the_diagnostic_example_of_the_usage_guide_is_what_the_checker_says(tmp_path, monkeypatch):
    """docs/usage.md shows the checker's output for spec/a1.spec with one ^{-1} left out: it must
    be that output, to the character (a stale example quotes lines the spec no longer has)."""
    from easpec.compiler.diagnostics import render_text
    from easpec.compiler.driver import compile_paths

    usage = (ROOT / "docs" / "usage.md").read_text(encoding="utf-8")
    shown = usage.split("Diagnostics look like mypy's", 1)[1].split("```\n", 2)[1]
    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    inverse = "aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}"
    (tmp_path / "spec").mkdir()
    (tmp_path / "spec" / "a1.spec").write_text(text.replace(inverse, inverse[:-len("^{-1}")], 1), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    result = compile_paths([tmp_path / "spec" / "a1.spec"], generate=False)
    assert render_text(result.diagnostics, result.sources) == shown


_RESULT_ROW = re.compile(r"^\| `(?P<behaviour>[a-z_]+)`(?: \(with \$a_2\$\))? \| (?P<rms>[0-9.]+) mm \| "
                         r"(?P<max>[0-9.]+) mm \| (?P<lost>\d+) of (?P<frames>\d+) \|$", re.M)


def test_the_results_table_is_what_spec_run_measures(tmp_path, in_root):
    """Each servo's row of the results table: `spec-run spec/ -b BEHAVIOUR --duration 20` gives
    its RMS and maximum error (to the digits written) and its lost frames (five 20 s runs, about
    15 s here: the table's figures cannot go stale)."""
    import json

    from easpec.harness.cli import main

    rows = list(_RESULT_ROW.finditer(README))
    assert len(rows) >= 5
    for row in rows:
        out = tmp_path / row["behaviour"]
        assert main(["spec/", "-b", row["behaviour"], "--duration", "20", "--out", str(out), "--no-plot", "-q"]) == 0
        m = json.loads((out / "metrics.json").read_text())
        for key, written in (("rms_error_m", row["rms"]), ("max_error_m", row["max"])):
            digits = len(written.split(".")[1])
            assert f"{m[key] * 1000:.{digits}f}" == written, (row["behaviour"], key, m[key])
        assert (m["target_lost_frames"], m["frames"]) == (int(row["lost"]), int(row["frames"])), row["behaviour"]
