"""The thesis's chapter-5 experiments, each a Hydra config ``torchladar/conf/experiment/<name>.yaml``.

``python -m torchladar experiment=<name>`` runs one (CSV, figure and numbers into the run
directory and ``results.json["experiment"]``); ``python -m torchladar -m
experiment=noise_tables,lo_snr,integration,mdp_modulation,mdp_nep,mdp_lo,range_accuracy``
runs them all.

=================  ==========================================================  ===============
name               what                                                        thesis
=================  ==========================================================  ===============
noise_tables       thermal, shot, coherent and direct-detection powers vs P_in tables 5-1..5-4
lo_snr             photodetector output SNR against LO power, -90 dBm return  figure 5-5
integration        output SNR for 1, 10, 100 coherent integrations             table 5-5
mdp_modulation     minimum detectable power against modulation index           table 5-6
mdp_nep            minimum detectable power against NEP                        table 5-7
mdp_lo             minimum detectable power against LO power                   table 5-8
range_accuracy     range RMSE against output SNR per estimator, CRLB, eq. 3-1  (section 3.2)
roc                Pd against Pfa beside Marcum Q and Swerling I               (section 3.2)
range_doppler      range-Doppler maps: Doppler estimate, resolution, aliasing  (section 6.2)
lo_rin             SNR against LO power with LO RIN: one photodiode, balanced  (beyond fig. 5-5)
chirp_nonlinearity range sidelobes, width: nonlinear chirp, reference correction (beyond)
adc                output SNR against ADC bits and full scale after LPF2          (beyond)
multimode          Pd of M speckle modes combined in power, against SNR and M     (section 6.2)
homodyne           output SNR against power: homodyne (90-degree hybrid) vs I/Q  (section 6.2)
scan               a range imager over a 3-D scene: images, point clouds, canopy  (section 6.2)
fmcw               FMCW vs the pulsed stretch mode at equal average power         (beyond)
excess_pulse       a pulse longer than the window: straddle, SNR, resolution      (beyond)
=================  ==========================================================  ===============
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Callable


def run_experiment(cfg: Any, out_dir: Path | None, echo: Callable = print) -> dict:
    """Run ``cfg.experiment.name``; it writes its CSV and figure into ``out_dir``."""
    module = importlib.import_module(f"torchladar.experiments.{cfg.experiment.name}")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    return module.run(cfg, out_dir, echo)
