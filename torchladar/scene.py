"""The target as the simulation sees it: delay relative to the range gate, power, phase.

A target at range R returns the transmitted field delayed by ``tau = 2R/c``; the receiver
opens its window at the gate delay ``tau_g = 2R_gate/c`` and the reference chirp starts there.
Everything in the window depends on the *difference* ``dtau = 2(R - R_gate)/c``, which is
computed from the range difference directly, so a 600 km target loses no precision to the
cancellation of two 4 ms delays.

Per-trial scenes: ``range_m`` and ``input_power_w`` may be tensors of shape ``(trials,)``; they
broadcast to ``(trials, 1, 1)`` against ``(trials, pulses, samples)`` signals. ``params`` holds
per-trial values of the system parameters that can be swept inside one batch
(:data:`SWEEPABLE`: LO power, NEP, modulation index); absent ones come from the config.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from torchladar.constants import SPEED_OF_LIGHT_M_S


#: system parameters that may vary across the trials of one batch
SWEEPABLE = ("lo_power_w", "nep_w_rthz", "modulation_index")


@dataclass
class Scene:
    """One target per trial. ``range_m``, ``input_power_w``: float or ``(trials,)`` tensors."""

    range_m: torch.Tensor
    gate_m: float
    input_power_w: torch.Tensor
    phase_rad: float = 0.0
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        for k in self.params:
            if k not in SWEEPABLE:
                raise ValueError(f"params[{k!r}] cannot vary per trial: use one of {', '.join(SWEEPABLE)}")
        self.params = {k: torch.as_tensor(v, dtype=torch.float64).reshape(-1) for k, v in self.params.items()}
        for k, v in self.params.items():
            if torch.any(v < 0) or not torch.all(torch.isfinite(v)):
                raise ValueError(f"params[{k!r}] must be finite and >= 0, got {v.tolist()}")
        self.range_m = torch.as_tensor(self.range_m, dtype=torch.float64).reshape(-1)
        self.input_power_w = torch.as_tensor(self.input_power_w, dtype=torch.float64).reshape(-1)
        if torch.any(self.range_m <= 0):
            raise ValueError(f"range_m must be > 0, got {self.range_m.tolist()}")
        if torch.any(self.input_power_w < 0) or not torch.all(torch.isfinite(self.input_power_w)):
            raise ValueError(f"input_power_w must be finite and >= 0, got {self.input_power_w.tolist()}")
        if self.gate_m < 0:
            raise ValueError(f"gate_m must be >= 0, got {self.gate_m}")

    @property
    def per_trial(self) -> bool:
        """True when range, power or a swept parameter varies across trials."""
        return (self.range_m.numel() > 1 or self.input_power_w.numel() > 1
                or any(v.numel() > 1 for v in self.params.values()))

    @property
    def rows(self) -> int:
        """Distinct scenes held: 1, or the number of trials when anything varies per trial."""
        return max([self.range_m.numel(), self.input_power_w.numel()] + [v.numel() for v in self.params.values()])

    def value(self, name: str, default: float):
        """A swept parameter as ``(trials or 1, 1, 1)`` float64, or ``default`` (a float)."""
        v = self.params.get(name)
        return default if v is None else v.reshape(-1, 1, 1)

    def delay_offset_s(self) -> torch.Tensor:
        """``dtau = 2*(R - R_gate)/c`` [s], shape ``(trials or 1, 1, 1)``, float64."""
        return (2.0 * (self.range_m - self.gate_m) / SPEED_OF_LIGHT_M_S).reshape(-1, 1, 1)

    def power_w(self) -> torch.Tensor:
        """Received optical power averaged over the pulse [W], shape ``(trials or 1, 1, 1)``."""
        return self.input_power_w.reshape(-1, 1, 1)

    def select(self, trials: slice) -> "Scene":
        """The scene of a chunk of trials (per-trial tensors sliced, scalars kept)."""
        pick = lambda v: v[trials] if v.numel() > 1 else v  # noqa: E731
        return Scene(pick(self.range_m), self.gate_m, pick(self.input_power_w), self.phase_rad,
                     {k: pick(v) for k, v in self.params.items()})
