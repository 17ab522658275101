"""The five commands as the ecosystem expects them: each says its version, and none takes an
abbreviated option (``spec-compile --chec`` would otherwise run ``--check``)."""
from __future__ import annotations

import pytest

from easpec.compiler import __version__
from easpec.compiler.cli import main as spec_compile
from easpec.docgen.cli import main as spec_doc
from easpec.harness.agent_process import main as spec_agent
from easpec.harness.cli import main as spec_run
from easpec.testing.cli import main as spec_test

COMMANDS = {"spec-compile": spec_compile, "spec-run": spec_run, "spec-doc": spec_doc, "spec-test": spec_test,
            "spec-agent": spec_agent}


@pytest.mark.parametrize("name", COMMANDS)
def test_each_command_says_its_version(name, capsys):
    with pytest.raises(SystemExit) as exited:
        COMMANDS[name](["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.strip() == f"{name} {__version__}"


@pytest.mark.parametrize("name", COMMANDS)
def test_no_command_takes_an_abbreviated_option(name, capsys):
    """``--vers`` is not ``--version``: a usage error (exit 2), no version printed."""
    with pytest.raises(SystemExit) as exited:
        COMMANDS[name](["--vers"])
    assert exited.value.code == 2
    out, err = capsys.readouterr()
    assert __version__ not in out and "error" in err


def test_an_install_hint_works_where_the_user_is(tmp_path):
    """In a checkout: the editable install of that checkout; installed from the index: the package."""
    from conftest import ROOT

    from easpec.harness.extras import install_hint

    assert install_hint("rerun", ROOT) == f"pip install -e '{ROOT}[rerun]'"
    assert install_hint("rerun", tmp_path) == "pip install 'easpec[rerun]'"  # (no pyproject.toml of easpec there)
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "other"\n')
    assert install_hint("video", tmp_path) == "pip install 'easpec[video]'"


@pytest.mark.parametrize("name, module, inner", [("spec-doc", "easpec.docgen.cli", "read"),
                                                 ("spec-test", "easpec.testing.agents", "load_agent")])
def test_ctrl_c_ends_a_long_command_with_a_line_not_a_traceback(name, module, inner, monkeypatch, capsys, in_root):
    import importlib

    cli = importlib.import_module(module)

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, inner, interrupted)
    argv = ["spec/", "-o", "/tmp/easpec-never-written"] if name == "spec-doc" else ["spec/"]
    assert COMMANDS[name](argv) == 130
    err = capsys.readouterr().err
    assert err.strip() == f"{name}: interrupted"
