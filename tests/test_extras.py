"""The optional extras: what a plain install (``pip install torchladar``) says when a tool needs one."""

from __future__ import annotations

import sys

import pytest

from torchladar import collect as tc


def test_collect_without_pandas_names_the_sweep_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` now raises ModuleNotFoundError
    assert tc.main([str(tmp_path)]) == tc.EXIT_USAGE == 2
    err = capsys.readouterr().err
    assert "pandas is not installed" in err and 'pip install "torchladar[sweep]"' in err
    assert "Traceback" not in err
    monkeypatch.setattr(sys, "argv", ["torchladar-collect", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_:
        tc.cli()
    assert exit_.value.code == 2


def test_collect_help_needs_no_pandas(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(SystemExit) as exit_:
        tc.main(["--help"])
    assert exit_.value.code == 0 and "sweep_dir" in capsys.readouterr().out
