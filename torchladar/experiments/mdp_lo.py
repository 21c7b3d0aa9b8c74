"""Thesis table 5-8 and figure 5-28 (section 5.7): minimum detectable power against the LO
power P_LO = 0.05, 0.5, 5 mW (thesis: 3.6, 0.36, 0.036 pW, i.e. exactly 1/P_LO).

System: ``system=thesis_simulation`` with ``system.lo_power_w`` swept. See
:mod:`torchladar.experiments._mdp_table`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torchladar.experiments._mdp_table import run_table

NAME = "mdp_lo"
THESIS_PW = {5e-5: 3.6, 5e-4: 0.36, 5e-3: 0.036}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    values = [float(v) for v in (cfg.experiment.lo_powers_w or THESIS_PW)]
    return run_table(cfg, out_dir, echo, name=NAME, thesis="table 5-8 / fig. 5-28", key="system.lo_power_w",
                     values=values, thesis_pw=THESIS_PW, default_value=5e-4, x_label="LO power [mW]",
                     x_scale="log", x_display=lambda v: v * 1e3)
