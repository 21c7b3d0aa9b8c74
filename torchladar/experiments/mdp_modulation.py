"""Thesis table 5-6 and figure 5-26 (section 5.5): minimum detectable power against the
modulation index a = 0.3, 0.45, 0.6, 0.75, 0.9, 1 (thesis: 2.8, 1.4, 1, 0.5, 0.4, 0.4 pW).

System: section 5.3's parameters (``system=thesis_simulation``) with ``system.modulation_index``
swept. Physical MDP for both receivers, the analytic iq value and the thesis-compatible model:
see :mod:`torchladar.experiments._mdp_table`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torchladar.experiments._mdp_table import run_table

NAME = "mdp_modulation"
THESIS_PW = {0.3: 2.8, 0.45: 1.4, 0.6: 1.0, 0.75: 0.5, 0.9: 0.4, 1.0: 0.4}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    values = [float(v) for v in (cfg.experiment.modulation_indices or THESIS_PW)]
    return run_table(cfg, out_dir, echo, name=NAME, thesis="table 5-6 / fig. 5-26", key="system.modulation_index",
                     values=values, thesis_pw=THESIS_PW, default_value=0.9, x_label="modulation index a")
