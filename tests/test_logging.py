"""Logging (torchladar/logs.py): the plan, the link budget, the report and warnings are records of
the ``torchladar`` logger. Under the Hydra application they reach the console (message alone) and
``<run dir>/app.log`` (with timestamps), at the levels the command line sets; a library user gets
each line once, whether or not logging is configured."""

from __future__ import annotations

import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest

from torchladar.app import compose, run
from torchladar.logs import ConsoleFormatter, console_unless_configured

from conftest import SHORT

FAST = ["sim.fidelity=budget", *SHORT]
STAMP = re.compile(r"^\[\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+\]\[torchladar\]\[(INFO|WARNING|DEBUG)\] - ", re.M)


def app(run_dir: Path, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "torchladar", *FAST, *overrides, f"hydra.run.dir={run_dir}"],
                          capture_output=True, text=True, cwd=run_dir.parent)


def test_a_run_logs_its_report_to_the_console_and_app_log(tmp_path):
    out = app(tmp_path / "run")
    assert out.returncode == 0, out.stderr
    log = (tmp_path / "run" / "app.log").read_text()
    for text in ("link budget (physical conventions)", "plan: fidelity budget", "simulation (budget",
                 "detection probability", "results: "):
        assert text in log, text
        assert out.stdout.count(text) == 1, text  # once on the console
    assert STAMP.search(log) and not STAMP.search(out.stdout)  # timestamps in the file only
    assert out.stdout.startswith("torchladar: system=")
    assert "composed config" not in log  # DEBUG is off by default


def test_log_levels_are_set_from_the_command_line(tmp_path):
    quiet = app(tmp_path / "quiet", "hydra.job_logging.root.level=WARNING")
    assert quiet.returncode == 0, quiet.stderr
    assert "simulation (budget" not in quiet.stdout + (tmp_path / "quiet" / "app.log").read_text()
    assert (tmp_path / "quiet" / "results.json").exists()
    verbose = app(tmp_path / "verbose", "hydra.verbose=torchladar")
    assert verbose.returncode == 0, verbose.stderr
    log = (tmp_path / "verbose" / "app.log").read_text()
    assert "[DEBUG] - composed config:" in log and "simulation (budget" in log
    assert "DEBUG: composed config:" in verbose.stdout


@pytest.fixture
def bare_logging(monkeypatch):
    """Call it in the test body to get the logging of a script that configured none: pytest's
    capture handlers, which it adds to the root logger for the test's call, set aside."""
    def bare() -> logging.Logger:
        monkeypatch.setattr(logging.root, "handlers", [])
        logger = logging.getLogger("torchladar")
        monkeypatch.setattr(logger, "handlers", [])
        monkeypatch.setattr(logger, "level", logging.NOTSET)
        return logger

    return bare


def test_a_library_run_without_logging_prints_each_line_once(bare_logging, capsys, tmp_path):
    no_logging = bare_logging()
    run(compose(FAST), tmp_path)
    out = capsys.readouterr().out
    assert out.count("simulation (budget") == 1 and out.count("link budget (") == 1
    assert no_logging.handlers == [] and no_logging.level == logging.NOTSET  # left as it was found


def test_a_library_run_with_logging_configured_uses_those_handlers_only(bare_logging, capsys, tmp_path):
    no_logging = bare_logging()
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append
    logging.root.addHandler(handler)
    no_logging.setLevel(logging.INFO)
    try:
        run(compose(FAST), tmp_path)
    finally:
        logging.root.removeHandler(handler)
    assert capsys.readouterr().out == ""
    messages = [r.getMessage() for r in records if r.name == "torchladar"]
    assert sum(m.startswith("simulation (budget") for m in messages) == 1


def test_console_formatter_marks_everything_but_info():
    def record(level):
        return logging.LogRecord("torchladar", level, __file__, 1, "the message", (), None)

    fmt = ConsoleFormatter()
    assert fmt.format(record(logging.INFO)) == "the message"
    assert fmt.format(record(logging.WARNING)) == "WARNING: the message"
    assert fmt.format(record(logging.DEBUG)) == "DEBUG: the message"


def test_console_unless_configured_restores_the_logger(bare_logging, capsys):
    no_logging = bare_logging()
    with console_unless_configured():
        no_logging.info("shown")
    no_logging.info("not shown")  # no handler any more: INFO falls below logging.lastResort
    assert capsys.readouterr().out == "shown\n"
