"""The targets as the simulation sees them: delay relative to the range gate, power, phase.

A target at range R returns the transmitted field delayed by ``tau = 2R/c``; the receiver
opens its window at the gate delay ``tau_g = 2R_gate/c`` and the reference chirp starts there.
Everything in the window depends on the *difference* ``dtau = 2(R - R_gate)/c``, which is
computed from the range difference directly, so a 600 km target loses no precision to the
cancellation of two 4 ms delays.

Per-trial scenes: ``range_m`` and ``input_power_w`` may be tensors of shape ``(trials,)``; they
broadcast to ``(trials, 1, 1)`` against ``(trials, pulses, samples)`` signals. ``params`` holds
per-trial values of the system parameters that can be swept inside one batch
(:data:`SWEEPABLE`: LO power, NEP, modulation index); absent ones come from the config.

Several point targets: ``range_m`` and ``input_power_w`` of shape ``(trials or 1, targets)``,
``phase_rad`` a float, ``(targets,)`` or ``(trials, targets)``. Their fields add at the photodiode (returns within one
range cell interfere). ``range_m``, ``input_power_w`` and ``phase_rad`` then read as the *first*
target's (the one the scalar figures of merit refer to); :attr:`Scene.ranges_m`,
:attr:`Scene.powers_w` and :attr:`Scene.phases_rad` hold every target's, and :meth:`Scene.target`
gives one target as a scene of its own (the levels that are linear in the return field sum them).

Each target's own motion and target model (``scene.targets[k].velocity_m_s``, ``.model``) are not
held here: they are the run's :class:`~torchladar.impairments.ImpairmentModel`'s
(``target_dopplers_hz``, ``target_models``, :meth:`~torchladar.impairments.ImpairmentModel.target_factors`),
indexed as :meth:`Scene.each_target` lists the targets; target ``k`` of ``each_target()`` gets
``f_D,k = -2*(v_k - v_platform)/lambda`` and its own factor ``g_k``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import torch

from torchladar.constants import SPEED_OF_LIGHT_M_S


#: system parameters that may vary across the trials of one batch
SWEEPABLE = ("lo_power_w", "nep_w_rthz", "modulation_index")


#: the spacing of a range tensor's values [m] beyond which a Scene warns that a narrower dtype than
#: float64 has rounded them (float32 passes it from about 84 m; at 600 km it holds 6-7 cm)
COARSE_RANGE_STEP_M = 1e-5


@dataclass
class Scene:
    """The targets of each trial. ``range_m``, ``input_power_w``: a float, ``(trials,)`` (one
    target), or ``(trials or 1, targets)``; ``phase_rad``: a float, ``(targets,)`` or ``(trials or 1, targets)``."""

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
        if isinstance(self.range_m, torch.Tensor) and self.range_m.is_floating_point() \
                and torch.finfo(self.range_m.dtype).bits < 64 and self.range_m.numel():
            far = float(torch.nan_to_num(self.range_m.detach().abs(), nan=0.0, posinf=0.0).max())
            step = far * torch.finfo(self.range_m.dtype).eps  # the tensor's spacing at its largest range
            if step > COARSE_RANGE_STEP_M:
                warnings.warn(f"range_m is a {self.range_m.dtype} tensor: at {far:.6g} m it holds ranges to {step:.2g} "
                              "m before the simulator takes it as float64; pass a float64 tensor", stacklevel=3)
        ranges = torch.as_tensor(self.range_m, dtype=torch.float64)
        powers = torch.as_tensor(self.input_power_w, dtype=torch.float64)
        count = max(ranges.shape[1] if ranges.ndim == 2 else 1, powers.shape[1] if powers.ndim == 2 else 1)
        as_table = lambda v: v.reshape(-1, 1) if v.ndim < 2 else v  # noqa: E731
        self.ranges_m, self.powers_w = (as_table(v).expand(-1, count) if as_table(v).shape[1] == 1 else as_table(v)
                                        for v in (ranges, powers))
        if self.ranges_m.shape[1] != count or self.powers_w.shape[1] != count or ranges.ndim > 2 or powers.ndim > 2:
            raise ValueError(f"range_m {tuple(ranges.shape)} and input_power_w {tuple(powers.shape)} must be "
                             "(trials,) for one target, or (trials or 1, targets) with the same targets")
        phases = torch.as_tensor(self.phase_rad, dtype=torch.float64)
        phases = phases.reshape(1, -1) if phases.ndim < 2 else phases
        phases = phases.expand(-1, count) if phases.shape[1] == 1 else phases
        if phases.ndim > 2 or phases.shape[1] != count or not torch.all(torch.isfinite(phases)):
            raise ValueError(f"phase_rad {tuple(phases.shape)} must be a finite float, one per target ({count}) "
                             "or (trials, targets)")
        self.phases_rad = phases  # (trials or 1, targets)
        # the first target's, as one target's scene always had them (bitwise the same tensors for one)
        self.range_m = ranges.reshape(-1) if count == 1 else self.ranges_m[:, 0]
        self.input_power_w = powers.reshape(-1) if count == 1 else self.powers_w[:, 0]
        if not isinstance(self.phase_rad, float):  # a float, or (trials or 1, 1, 1)
            self.phase_rad = float(phases[0, 0]) if phases.shape[0] == 1 else phases[:, 0].reshape(-1, 1, 1)
        if self.ranges_m.shape[0] == 0 or self.powers_w.shape[0] == 0:
            raise ValueError("range_m and input_power_w must hold at least one trial's value (an empty batch)")
        if not torch.all(torch.isfinite(self.ranges_m) & (self.ranges_m > 0)):
            raise ValueError(f"range_m must be finite and > 0, got {self.ranges_m.tolist()}")
        sizes = {"range_m": self.ranges_m.shape[0], "input_power_w": self.powers_w.shape[0],
                 "phase_rad": self.phases_rad.shape[0], **{f"params[{k!r}]": v.numel() for k, v in self.params.items()}}
        if len(set(sizes.values()) - {1}) > 1:
            raise ValueError("the per-trial values must have one row each or the same number of trials: "
                             + ", ".join(f"{k} {n}" for k, n in sizes.items()))
        if torch.any(self.powers_w < 0) or not torch.all(torch.isfinite(self.powers_w)):
            raise ValueError(f"input_power_w must be finite and >= 0, got {self.powers_w.tolist()}")
        if self.gate_m < 0:
            raise ValueError(f"gate_m must be >= 0, got {self.gate_m}")

    @property
    def targets(self) -> int:
        """The number of point targets per trial."""
        return self.ranges_m.shape[1]

    def target(self, i: int) -> "Scene":
        """Target ``i`` alone, as a one-target scene (the same parameters)."""
        return Scene(self.ranges_m[:, i], self.gate_m, self.powers_w[:, i], self.phases_rad[:, i:i + 1], self.params)

    def each_target(self) -> list["Scene"]:
        """Every target as a one-target scene; this scene itself when it has one."""
        return [self] if self.targets == 1 else [self.target(i) for i in range(self.targets)]

    def total_power_w(self) -> torch.Tensor:
        """The received optical power of all the targets [W], ``(trials or 1, 1, 1)`` (their
        mean-power sum: the photodiode's shot noise)."""
        return self.power_w() if self.targets == 1 else self.powers_w.sum(-1).reshape(-1, 1, 1)

    @property
    def per_trial(self) -> bool:
        """True when range, power or a swept parameter varies across trials."""
        return self.rows > 1

    @property
    def rows(self) -> int:
        """Distinct scenes held: 1, or the number of trials when anything varies per trial."""
        return max([self.ranges_m.shape[0], self.powers_w.shape[0], self.phases_rad.shape[0]]
                   + [v.numel() for v in self.params.values()])

    def distinct(self) -> tuple[list[int], torch.Tensor]:
        """The scene's distinct trials: the first trial of each distinct one (every target's range,
        power and phase and the swept parameters, equal in value), in the order they first appear,
        and for each of the :attr:`rows` trials the index of its distinct scene, ``(rows,)`` int64.

        >>> first, of_trial = Scene(torch.tensor([5.0, 5.0, 7.0, 5.0]), 0.0, 1e-9).distinct()
        >>> first, of_trial.tolist()
        ([0, 2], [0, 0, 1, 0])
        """
        n = self.rows
        columns = [self.ranges_m, self.powers_w, self.phases_rad,
                   *(self.params[k].reshape(-1, 1) for k in sorted(self.params))]
        table = torch.cat([c.detach().to(torch.float64).expand(n, -1) for c in columns], dim=1)
        _, of_trial = torch.unique(table, dim=0, return_inverse=True)
        first = torch.full((int(of_trial.max()) + 1,), n, dtype=torch.int64)
        first = first.scatter_reduce(0, of_trial, torch.arange(n), "amin")
        order = torch.argsort(first)  # the distinct scenes in the order their first trials come
        rank = torch.empty_like(order)
        rank[order] = torch.arange(len(order))
        return first[order].tolist(), rank[of_trial]

    def trial(self, i: int) -> tuple["Scene", dict[str, float]]:
        """Trial ``i`` as a scene of its own (one row, no swept parameters), and its swept
        parameters' values (:data:`SWEEPABLE`: the system's, for that trial)."""
        one = self.select(slice(i, i + 1)) if self.per_trial else self
        values = {k: float(v.reshape(-1)[0]) for k, v in one.params.items()}
        return Scene(one.ranges_m, one.gate_m, one.powers_w, one.phases_rad), values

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
        pick = lambda v: v[trials] if v.shape[0] > 1 else v  # noqa: E731
        if self.targets > 1 or self.phases_rad.shape[0] > 1:
            return Scene(pick(self.ranges_m), self.gate_m, pick(self.powers_w), pick(self.phases_rad),
                         {k: pick(v) for k, v in self.params.items()})
        return Scene(pick(self.range_m), self.gate_m, pick(self.input_power_w), self.phase_rad,
                     {k: pick(v) for k, v in self.params.items()})
