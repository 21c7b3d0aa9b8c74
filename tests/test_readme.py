"""The README cannot drift: its configuration table is the one the schema generates, and every
command of its ```bash blocks runs (``slow``), at a tiny size, in a scratch directory.

Commands run as written, with ``sim.trials=2 sim.pulses=1 sim.plots=false`` in place of their own
values and their run or sweep directory in the scratch directory; placeholders (``<date>/<time>``,
``/abs/path/to``) are filled in. Lines skipped, each for a reason, are listed in :data:`SKIPS`.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
TINY = {"sim.trials": "2", "sim.pulses": "1", "sim.plots": "false"}

#: a line containing any of these is not run, for the reason given
SKIPS = {
    "python3 -m venv": "creates a virtual environment and installs into it",
    "pip install": "installs packages",
    "git clone": "needs the network",
    "cd ": "changes directory outside the scratch directory",
    "python -m pytest": "the test suite itself",
    "python -m benchmarks": "a long benchmark",
    "python -m tools.": "a long document generator",
}


def bash_blocks(text: str) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", text, flags=re.S)


def test_the_config_table_is_the_generated_one():
    from tools.config_table import generated_block, table

    assert generated_block(README.read_text()) == table(), \
        "README.md's config table is stale: python -m tools.config_table --write README.md"


def test_the_config_table_lists_every_group_key_and_estimator():
    from omegaconf import OmegaConf

    from torchladar.compose import compose
    from torchladar.estimation import ESTIMATORS
    from tools.config_table import generated_block

    block = generated_block(README.read_text())
    cfg = OmegaConf.to_container(compose([]))
    for group, keys in cfg.items():
        assert f"**`{group}`**" in block
        for key in keys:
            assert f"| `{group}.{key}" in block, f"{group}.{key} missing from the README's table"
    estimator = [ln for ln in block.splitlines() if ln.startswith("| `receiver.estimator`")][0]
    assert all(name in estimator for name in ESTIMATORS)
    for option in (ROOT / "torchladar" / "conf" / "experiment").glob("*.yaml"):
        assert f"`{option.stem}`" in block


def _is_sweep(words: list[str]) -> bool:
    return "-m" in words[3 if words[0] == "python" else 1:]


def _tiny(words: list[str], where: Path, num: int) -> list[str]:
    sweep = _is_sweep(words)
    kept = [w for w in words if w.split("=", 1)[0] not in TINY]
    return kept + [f"{k}={v}" for k, v in TINY.items()] + [
        f"hydra.sweep.dir={where / f'sweep_{num}'}" if sweep else f"hydra.run.dir={where / f'run_{num}'}"]


def script(block: str, where: Path) -> tuple[str, list[str], list[str]]:
    """The block as a bash script run in ``where``, the commands it runs and the lines it skips."""
    out, ran, skipped, heredoc, sweep = [], [], [], None, None
    for num, line in enumerate(block.splitlines()):
        if heredoc is not None:
            out.append(line)
            heredoc = None if line.strip() == heredoc else heredoc
            continue
        if m := re.search(r"<<'(\w+)'", line):
            heredoc = m.group(1)
        reason = next((why for pattern, why in SKIPS.items() if pattern in line), None)
        if reason:
            skipped.append(f"{line.strip()}  [{reason}]")
            continue
        command = line.split("  #")[0].strip().replace("/abs/path/to/my_conf", str(where / "my_conf"))
        words = shlex.split(command) if command and heredoc is None else []
        if words[:3] == ["python", "-m", "torchladar"] or words[:1] == ["torchladar"]:
            words = _tiny(words, where, num)
            sweep = where / f"sweep_{num}" if _is_sweep(words) else sweep
            command = shlex.join(words)
        elif words[:1] == ["torchladar-collect"] and sweep is not None:
            command = command.replace("runs/multirun/<date>/<time>", str(sweep))
        if command:
            ran.append(command)
        out.append(command if heredoc is None else line)
    return "set -euo pipefail\n" + "\n".join(out) + "\n", ran, skipped


BLOCKS = bash_blocks(README.read_text())


def test_the_readme_has_commands_to_run():
    assert len(BLOCKS) >= 4


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_every_readme_command_runs(index, tmp_path):
    pytest.importorskip("pandas")  # torchladar-collect
    text, ran, skipped = script(BLOCKS[index], tmp_path)
    if not ran:
        assert skipped, "a bash block with nothing to run and nothing skipped"
        pytest.skip("; ".join(skipped))
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    out = subprocess.run(["bash", "-c", text], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert out.returncode == 0, f"{text}\n--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}"
