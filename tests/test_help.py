"""``python -m torchladar --help`` (torchladar/conf/hydra/help/torchladar.yaml): what torchladar is,
every config group with its options, and examples; every example, and every command of the
README, is a command that composes and validates."""

from __future__ import annotations

import itertools
import re
import shlex
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from torchladar.app import CONF_DIR, compose
from torchladar.validation import check_overrides, validate

GROUPS = ["system", "scene", "receiver", "sim", "budget", "impairments", "experiment"]
README = Path(__file__).resolve().parents[1] / "README.md"
FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--info", "-i"}


@pytest.fixture(scope="module")
def help_text() -> str:
    out = subprocess.run([sys.executable, "-m", "torchladar", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def examples(text: str) -> list[str]:
    """The commands under the help's "== Examples ==" heading (its indented lines, comments left out)."""
    lines = text.split("== Examples ==\n", 1)[1].splitlines()
    block = list(itertools.takewhile(lambda line: line.startswith("  "), lines))
    return [line.strip() for line in block if line.strip() and not line.strip().startswith("#")]


def overrides_of(command: str) -> list[str]:
    """The overrides of a ``python -m torchladar`` / ``torchladar`` command line (its flags left out)."""
    words = shlex.split(command, comments=True)
    prog = 3 if words[:3] == ["python", "-m", "torchladar"] else 1
    assert words[:prog] in (["python", "-m", "torchladar"], ["torchladar"]), command
    out, skip = [], False
    for w in words[prog:]:
        if skip:
            skip = False
        elif w in FLAGS_WITH_VALUE:
            skip = True
        elif not w.startswith("-"):
            out.append(w)
    return out


def jobs(overrides: list[str]) -> list[list[str]]:
    """Every job of a sweep (``a,b,c``, ``range(...)``): the cartesian product, as Hydra expands it."""
    choices = []
    for text, parsed in zip(overrides, OverridesParser.create().parse_overrides(overrides)):
        if parsed.is_sweep_override():
            key = parsed.get_key_element()
            choices.append([f"{key}={v}" for v in parsed.sweep_string_iterator()])
        else:
            choices.append([text])
    return [list(combo) for combo in itertools.product(*choices)]


def composes_and_validates(command: str) -> int:
    overrides = overrides_of(command)
    check_overrides(overrides)  # what the console entry point checks first
    runs = jobs(overrides)
    for job in runs:
        validate(compose(job))
    return len(runs)


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def test_help_says_what_torchladar_is_and_shows_examples(help_text):
    assert help_text.startswith("torchladar: a batched PyTorch simulator of a coherent laser radar")
    assert "== Examples ==" in help_text
    assert "schema" not in help_text.lower()  # the type nodes of the groups are not options
    assert len(examples(help_text)) >= 8


def test_help_lists_every_option_of_every_group_and_its_default(help_text):
    listing = help_text.split("== Config groups (group=option) ==\n", 1)[1].split("\n\n", 1)[0]
    rows: dict[str, str] = {}
    group = None
    for line in listing.splitlines():
        m = re.match(r"^  (\S+)\s+(.*)$", line)
        if m:
            group = m.group(1)
            rows[group] = m.group(2)
        elif group is not None and rows[group].endswith(","):  # an option list continued
            rows[group] += " " + line.strip()
    assert set(GROUPS) <= set(rows)
    listed_defaults = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "config.yaml").defaults)
    defaults = {k: v for d in listed_defaults if isinstance(d, dict) for k, v in d.items()}
    for g in GROUPS:
        listed = [o.strip() for o in rows[g].split(",")]
        marked = [o.removesuffix(" (default)") for o in listed if o.endswith(" (default)")]
        assert sorted(o.removesuffix(" (default)") for o in listed) == options(g), g
        assert marked == [defaults[g]], g
        rest = [o for o in listed if not o.endswith(" (default)")]
        assert listed[0].endswith(" (default)") and rest == sorted(rest), g  # the default, then the rest sorted


def test_every_example_composes_and_validates(help_text):
    commands = examples(help_text)
    sweep_dirs = []
    for command in commands:
        if command.startswith("torchladar-collect"):
            continue
        assert composes_and_validates(command) >= 1, command
        sweep_dirs += [o.split("=", 1)[1] for o in overrides_of(command) if o.startswith("hydra.sweep.dir=")]
    assert any(" -m " in c for c in commands)  # a sweep among them
    collectors = [c for c in commands if c.startswith("torchladar-collect")]
    assert collectors
    for command in collectors:  # it reads the sweep directory an example above writes
        assert shlex.split(command)[1] in sweep_dirs, command
    assert {e.name: e.value for e in entry_points(group="console_scripts")}["torchladar-collect"] \
        == "torchladar.collect:cli"


def readme_commands() -> list[str]:
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), re.S)
    lines = [line.strip() for b in blocks for line in b.splitlines()]
    # commands, not the setup lines; the --config-dir ones need the user's my_conf/ (tests/test_config.py)
    return [c for c in lines if re.match(r"(python -m torchladar|torchladar)( |$)", c) and "my_conf" not in c]


def test_the_readmes_commands_compose_and_validate():
    commands = readme_commands()
    assert len(commands) >= 6
    for command in commands:
        assert composes_and_validates(command) >= 1, command


def test_the_readme_names_only_real_options():
    text = README.read_text()
    named = re.findall(r"(?<![\w./])(" + "|".join(GROUPS) + r")=([A-Za-z_]\w*)", text)
    own = set(re.findall(r"my_conf/(\w+)/(\w+)\.yaml", text))  # the option the README shows you how to add
    assert named and own
    for group, option in named:
        assert option in options(group) or (group, option) in own, \
            f"README: {group}={option} is not an option of {group}"
