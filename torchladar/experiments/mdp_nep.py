"""Thesis table 5-7 and figure 5-27 (section 5.6): minimum detectable power against the
photodiode's NEP = 2.4, 12, 24, 120, 240 pA/sqrt(Hz) (thesis: 0.0047, 0.1, 0.38, 11.2, 28 pW).

The thesis writes the NEP in A/sqrt(Hz) and in W/sqrt(Hz) (2.4e-11 in section 5.3, i.e. the
24 pA/sqrt(Hz) of this table); with resp = 1 A/W the two are numerically equal, and torchladar's
``system.nep_w_rthz`` is in W/sqrt(Hz). System: ``system=thesis_simulation`` with
``system.nep_w_rthz`` swept. See :mod:`torchladar.experiments._mdp_table`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torchladar.experiments._mdp_table import run_table

NAME = "mdp_nep"
THESIS_PW = {2.4e-12: 0.0047, 1.2e-11: 0.1, 2.4e-11: 0.38, 1.2e-10: 11.2, 2.4e-10: 28.0}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    values = [float(v) for v in (cfg.experiment.neps_w_rthz or THESIS_PW)]
    return run_table(cfg, out_dir, echo, name=NAME, thesis="table 5-7 / fig. 5-27", key="system.nep_w_rthz",
                     values=values, thesis_pw=THESIS_PW, default_value=2.4e-11,
                     x_label="NEP [pA/sqrt(Hz)] (= pW/sqrt(Hz) at 1 A/W)", x_scale="log",
                     x_display=lambda v: v * 1e12)
