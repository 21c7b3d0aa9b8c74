"""The Hydra application: ``python -m torchladar`` (or the ``torchladar`` console script).

Composes ``conf/config.yaml`` with the command-line overrides, validates it, prints the link
budget, runs the simulation at the configured fidelity and writes ``results.json`` (and
figures) into the run directory, ``runs/<date>/<time>/`` (``runs/multirun/...`` for ``-m``).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Any, Sequence

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from torchladar.config import ConfigError, register_configs, validate
from torchladar.link_budget import LinkBudget

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
log = logging.getLogger("torchladar")

register_configs()


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose the configuration in-process (for tests, notebooks and scripts)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))


def run(cfg: DictConfig, out_dir: Path | None = None, echo=print) -> dict[str, Any]:
    """Validate ``cfg``, evaluate the budget, simulate, and write ``results.json`` to ``out_dir``."""
    validate(cfg)
    budget = LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses)
    echo(f"torchladar: system={cfg.system.name} scene={cfg.scene.name} "
         f"receiver={cfg.receiver.detector} fidelity={cfg.sim.fidelity}")
    echo(f"link budget ({cfg.budget.name} conventions):\n{budget.table()}")
    results: dict[str, Any] = {"budget": budget.results()}
    if cfg.sim.fidelity != "budget":
        from torchladar.simulator import Simulator

        sim = Simulator.from_config(cfg, budget=budget)
        echo(sim.plan_text())
        outcome = sim.run()
        results["simulation"] = outcome.results
        echo(outcome.report(budget))
        if out_dir is not None and cfg.sim.plots:
            from torchladar.plots import save_figures

            for path in save_figures(outcome, out_dir, sim):
                echo(f"figure: {path}")
    results["config"] = OmegaConf.to_container(cfg, resolve=True)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / "results.json"
        path.write_text(json.dumps(results, indent=2, allow_nan=False))
        echo(f"results: {path}")
    return results


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        run(cfg, out_dir)
    except ConfigError as err:
        print(f"torchladar: configuration error: {err}", file=sys.stderr)
        sys.exit(2)


def main() -> None:
    """Console entry point (same as ``python -m torchladar``)."""
    _hydra_main()
