"""Gradients through the simulator: tensor-valued parameters, soft range read-outs, range fits.

The fidelity levels (:mod:`torchladar.levels`) are written in torch end to end, so with grad
enabled (:meth:`Simulator.run` switches it off; ``level.run_chunk`` does not) gradients flow from
the spectrum and every tap to the scene's tensors: ``range_m``, ``input_power_w`` and the
per-trial system parameters of :data:`torchladar.scene.SWEEPABLE` (LO power, NEP, modulation
index; ``Simulator.from_config(cfg, range_m=..., params=...)``). The other system parameters
arrive as Python floats from the config. :func:`build_level` builds a level whose config is a
plain namespace copy of the composed one with chosen parameters replaced by tensors;
:data:`DIFFERENTIABLE_PARAMS` lists, per level, those whose gradients are complete
(``tests/test_gradients.py`` gradchecks each one), and :func:`build_level` refuses the others:
somewhere in the package they are turned back into Python numbers, or their gradient is NaN
(:data:`BLOCKED_PARAMS`; :func:`graph_breaks` finds such places; ``docs/ml.md`` lists them).

Not differentiable (gradient zero or undefined, by construction):

* brick-wall masks and the chirp's on/off gate w.r.t. frequency, delay or edge (step functions;
  their gradient is zero almost everywhere, which is the correct derivative away from the steps);
* the rectifier ``|x|`` at ``x = 0`` (measure zero; PyTorch uses 0 there);
* the peak search's ``argmax`` (piecewise constant): the classical estimators are piecewise
  smooth in the spectrum, but their gradient jumps when the peak bin changes. The soft
  alternative is :func:`soft_peak_bins` / :func:`soft_range_m`.

>>> import torch
>>> from torchladar.app import compose
>>> cfg = compose(["sim.fidelity=beat", "receiver.detector=iq", "sim.dtype=float64",
...                "sim.thermal_noise=false", "sim.shot_noise=false", "scene.input_power_dbm=-80"])
>>> r = torch.tensor([600e3], dtype=torch.float64, requires_grad=True)
>>> level = build_level(cfg, r, 1e-11, params={"lo_power_w": torch.tensor(1e-3, dtype=torch.float64)})
>>> Y, _ = level.run_chunk(range(0, 1))
>>> est = soft_range_m(Y, level)
>>> est.backward()
>>> bool(abs(float(est.detach()) - 600e3) < 0.05 and r.grad is not None)
True
"""

from __future__ import annotations

import math
import sys
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable, Mapping

import torch
from omegaconf import OmegaConf

from torchladar.budget import range_from_beat_m
from torchladar.validation import validate, validate_seed
from torchladar.estimation import dtft_from_bins
from torchladar.levels import LEVELS
from torchladar.levels.common import Setup
from torchladar.scene import SWEEPABLE, Scene
from torchladar.waveform import window_length_s

_FILTER_EDGES = ("receiver_bandwidth_hz", "bpf1_low_hz", "bpf1_high_hz", "bpf2_low_hz", "bpf2_high_hz",
                 "lpf1_hz", "lpf2_hz")

#: System parameters that :func:`build_level` accepts as tensors, per level, with complete
#: gradients (each gradchecked in ``tests/test_gradients.py``). LO power, NEP and modulation
#: index travel in the scene (:data:`torchladar.scene.SWEEPABLE`, per trial or one value);
#: the others replace the config's float in the level's copy of ``cfg.system``. Filter edges
#: need ``system.filter_shape=butterworth`` (a brick wall's gradient w.r.t. its edge is zero).
_EVERY_LEVEL = ("lo_power_w", "nep_w_rthz", "modulation_index", "responsivity_a_w")
DIFFERENTIABLE_PARAMS: dict[str, tuple[str, ...]] = {
    "beat": _EVERY_LEVEL + _FILTER_EDGES,
    "baseband": _EVERY_LEVEL + ("receiver_bandwidth_hz", "bpf1_low_hz", "bpf1_high_hz", "bpf2_low_hz", "bpf2_high_hz"),
    "if": _EVERY_LEVEL,
    "passband": _EVERY_LEVEL,
}
#: Why the others are refused: where their gradient is lost or broken.
BLOCKED_PARAMS: dict[str, str] = {
    "lpf1_hz, lpf2_hz (baseband); every edge (if, passband)":
        "torchladar/filters.py MaskFilter.__init__ stores float(low_hz), float(high_hz) and caches the "
        "mask: the BandFilter stages of the receiver chain have no tensor edges",
}


# ------------------------------------------------------------------ levels with tensor parameters


def _namespace(node: Any) -> SimpleNamespace:
    return SimpleNamespace(**OmegaConf.to_container(node, resolve=True))


def build_level(cfg: Any, range_m, input_power_w, *, params: Mapping[str, torch.Tensor] | None = None,
                fidelity: str | None = None, seed: int | None = None, device: str | torch.device = "cpu",
                phase_rad: float | None = None):
    """A fidelity level (``BeatLevel``, ``BasebandLevel``, ...) for a scene of tensors.

    ``range_m``, ``input_power_w``: floats or ``(trials,)`` tensors (leaf tensors with
    ``requires_grad`` get gradients). ``params``: system parameters as tensors (0-d, or
    ``(trials,)`` for the scene's :data:`~torchladar.scene.SWEEPABLE` ones), each one of
    :data:`DIFFERENTIABLE_PARAMS` for the level. ``cfg`` is validated as composed; the level sees
    a namespace copy of it with the other ``params`` substituted (``fidelity``/``seed`` override
    ``sim.fidelity``/``sim.seed``). Call ``level.run_chunk(range(0, trials), want)`` with grad
    enabled. A level serves one backward pass: the scene's tensors (delays, amplitudes) are
    derived from ``range_m``, ``input_power_w`` and ``params`` when it is built, and their graph is
    freed by the first ``backward()``; build a new level (cheap) for each pass, as a training loop
    does for each batch.
    """
    validate(cfg)
    params = dict(params or {})
    sim = _namespace(cfg.sim)
    if fidelity is not None:
        sim.fidelity = fidelity
    if seed is not None:
        sim.seed = int(seed)
        validate_seed(sim)
    if sim.fidelity not in DIFFERENTIABLE_PARAMS:
        raise ValueError(f"fidelity = {sim.fidelity!r} is invalid here: use one of {', '.join(DIFFERENTIABLE_PARAMS)}"
                         " (the levels whose gradients are checked, docs/ml.md)")
    allowed = DIFFERENTIABLE_PARAMS[sim.fidelity]
    bad = [k for k in params if k not in allowed]
    if bad:
        raise ValueError(f"params {bad} are not differentiable at the {sim.fidelity!r} level (its gradient "
                         f"would be incomplete; see docs/ml.md): use {', '.join(allowed)}")
    if any(k in _FILTER_EDGES for k in params) and cfg.system.filter_shape != "butterworth":
        raise ValueError("filter-edge gradients need system.filter_shape=butterworth "
                         "(a brick wall's gradient w.r.t. its edge is zero)")
    system = _namespace(cfg.system)
    sweep = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in params.items() if k in SWEEPABLE}
    for k, v in params.items():
        if k not in sweep:
            value = torch.as_tensor(v, dtype=torch.float64)
            if value.dim() != 0:
                raise ValueError(f"params[{k!r}] has shape {tuple(value.shape)}: it is one value for the run, a 0-d "
                                 f"tensor; only {', '.join(SWEEPABLE)} may be per trial, (trials,)")
            setattr(system, k, value)
    groups = {k: _namespace(cfg[k]) for k in cfg.keys() if OmegaConf.is_dict(cfg[k])}  # every group, as read
    ns = SimpleNamespace(**{**groups, "system": system, "sim": sim})
    phase = cfg.scene.phase_rad if phase_rad is None else phase_rad
    if isinstance(phase, torch.Tensor) and phase.requires_grad:
        raise ValueError("phase_rad is not differentiable (the levels take the target's phase as a number): pass a "
                         "float, or the tensor detached")
    scene = Scene(range_m, cfg.scene.gate_m, input_power_w, phase, sweep) if sweep else \
        Scene(range_m, cfg.scene.gate_m, input_power_w, phase)
    dtype = torch.float64 if sim.dtype == "float64" else torch.float32
    setup = Setup(ns, scene, torch.device(device), dtype)
    return LEVELS[sim.fidelity](setup)


@contextmanager
def _record_scalar_conversions(found: set[str]):
    """Patch ``Tensor.__float__``/``__int__``/``__index__``/``item`` to note each call site that
    turns a tensor requiring grad into a Python number (PyTorch's own warning fires only once
    per process, so it cannot be used for this)."""
    names = ("__float__", "__int__", "__index__", "item")
    saved = {n: getattr(torch.Tensor, n) for n in names}

    def wrap(name):
        orig = saved[name]

        def conv(self, *a, **k):
            if self.requires_grad:
                f = sys._getframe(1)
                found.add(f"{f.f_code.co_filename}:{f.f_lineno}")
            return orig(self, *a, **k)

        return conv

    try:
        for n in names:
            setattr(torch.Tensor, n, wrap(n))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Converting a tensor with requires_grad")
            yield found
    finally:
        for n, f in saved.items():
            setattr(torch.Tensor, n, f)


def graph_breaks(fn: Callable[[], Any]) -> list[str]:
    """Where ``fn()`` turns a tensor that requires grad into a Python number (``file:line``).

    ``float(t)``, ``math.sqrt(t)``, ``int(t)`` on such a tensor return a number with no history:
    the gradient through that value is lost silently. Used to find what blocks a parameter's
    gradient (a break in an integer size, e.g. the number of range bins, is harmless).
    """
    found: set[str] = set()
    with _record_scalar_conversions(found):
        fn()
    return sorted(found)


# ------------------------------------------------------------------------------ soft read-outs


def candan_offsets(spectrum: torch.Tensor, dft_length: int | None = None) -> torch.Tensor:
    """Candan's sub-bin offset computed at *every* bin (``(..., K)``, clamped to +/- 0.5).

    ``delta_k = tan(pi/N)/(pi/N) * Re[(Y[k-1] - Y[k+1]) / (2*Y[k] - Y[k-1] - Y[k+1])]``: at the
    peak bin this is :func:`torchladar.estimation.interpolate_peak`'s ``candan``; the window's
    end bins get 0, as there.
    """
    K = spectrum.shape[-1]
    y0 = spectrum[..., 1:-1]
    ym, yp = spectrum[..., :-2], spectrum[..., 2:]
    den = 2 * y0 - ym - yp
    ok = den.abs() > 0
    safe = torch.where(ok, den, torch.ones_like(den))
    ratio = torch.where(ok, (ym - yp) / safe, torch.zeros_like(den)).real
    n = dft_length or K
    delta = (math.tan(math.pi / n) / (math.pi / n) * ratio).clamp(-0.5, 0.5)
    zero = delta.new_zeros(delta.shape[:-1] + (1,))
    return torch.cat([zero, delta, zero], dim=-1)


def soft_peak_bins(spectrum: torch.Tensor, temperature: float = 1.0, refine: str | None = "candan",
                   dft_length: int | None = None) -> torch.Tensor:
    """Differentiable peak position (fractional window index, ``(...,)``): the soft argmax.

    ``w = softmax(P/(mean(P)*temperature))`` over the range bins, ``P = |Y|**2``; returns
    ``sum_k w_k*(k + delta_k)``. ``refine=None`` is the plain soft argmax (``delta = 0``): smooth,
    but biased towards the window centre by the noise floor's weight, and on a tone it is quantised
    towards the stronger bin as the temperature falls. ``refine="candan"`` adds Candan's offset
    computed at each bin (:func:`candan_offsets`), so that the bins of the main lobe all point at
    the same sub-bin peak: at low temperature this is the classical ``candan`` estimate with
    smooth weights instead of a hard argmax. ``temperature`` is in units of the spectrum's mean
    power: at 1 a bin ``x`` times the mean power gets weight ``e**x``. A spectrum of zeros has no
    peak: its weights are uniform (the window's centre), not NaN.
    """
    if not (temperature > 0 and math.isfinite(temperature)) or spectrum.shape[-1] < 1:
        raise ValueError(f"temperature = {temperature} over {spectrum.shape[-1]} bins is invalid: a temperature "
                         "> 0 and at least one bin")
    p = spectrum.abs() ** 2
    p = p.to(torch.float64) if p.dtype != torch.float64 else p
    mean = p.mean(-1, keepdim=True).clamp_min(torch.finfo(torch.float64).tiny)  # all zeros: 0/tiny, uniform weights
    w = torch.softmax(p / (mean * temperature), dim=-1)
    pos = torch.arange(spectrum.shape[-1], dtype=torch.float64, device=spectrum.device)
    if refine == "candan":
        pos = pos + candan_offsets(spectrum.to(torch.complex128), dft_length)
    elif refine is not None:
        raise ValueError(f"refine = {refine!r} is invalid: use None or 'candan'")
    return (w * pos).sum(-1)


def soft_range_m(spectrum: torch.Tensor, level, temperature: float = 1.0, refine: str | None = "candan"
                 ) -> torch.Tensor:
    """Range [m] from :func:`soft_peak_bins` (eq. 3-22) of a level's (or ``Simulator.level``'s)
    range-window spectrum; ``(...,)`` float64."""
    su = level.setup
    pos = soft_peak_bins(spectrum, temperature, refine, level.dft_length)
    bin_hz = 1.0 / window_length_s(su.system)  # the bins of the processed window, 1/T_w (docs/physics.md, section 11)
    return range_from_beat_m((pos + su.window_bins.start) * bin_hz, float(su.chirp_rate_hz_s), float(su.scene.gate_m))


# ----------------------------------------------------------------------------- fitting a range


def coherent_loss(model: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``1 - |<Y_m, Y_t>|**2/(|Y_m|**2 |Y_t|**2)`` over the last axis: 0 at a match, phase-blind.

    Sharp (its main lobe is one bin wide) with sidelobe minima at whole-bin offsets: a fine loss.
    A spectrum of zeros overlaps nothing: 1 (not 0/0).
    """
    num = (model.conj() * target).sum(-1).abs() ** 2
    den = (model.abs() ** 2).sum(-1) * (target.abs() ** 2).sum(-1)
    return 1 - num / den.clamp_min(torch.finfo(den.dtype).tiny)


def smoothed_power(spectrum: torch.Tensor, dft_length: int, oversample: int = 4, width_bins: float = 1.5
                   ) -> torch.Tensor:
    """The DTFT power on an ``oversample`` x finer grid, normalised to unit sum and smoothed by a
    Gaussian of ``width_bins``: a shift-invariant, unimodal picture of a tone's peak. A spectrum
    of zeros has no peak: uniform (as :func:`soft_peak_bins` reads it), not 0/0."""
    if not (int(dft_length) >= 1 and int(oversample) == oversample >= 1 and width_bins > 0):
        raise ValueError(f"dft_length = {dft_length}, oversample = {oversample}, width_bins = {width_bins} are invalid: "
                         "a DFT length >= 1, an integer oversampling >= 1 and a width > 0 bins")
    K = spectrum.shape[-1]
    nu = torch.arange(0, (K - 1) * oversample + 1, dtype=torch.float64, device=spectrum.device) / oversample
    p = dtft_from_bins(spectrum.to(torch.complex128), nu, dft_length).abs() ** 2
    total = p.sum(-1, keepdim=True)
    p = torch.where(total > 0, p / total.clamp_min(torch.finfo(torch.float64).tiny), 1.0 / p.shape[-1])
    half = int(math.ceil(4 * width_bins * oversample))
    x = torch.arange(-half, half + 1, dtype=torch.float64, device=spectrum.device) / oversample
    ker = torch.exp(-0.5 * (x / width_bins) ** 2)
    ker = (ker / ker.sum()).reshape(1, 1, -1)
    flat = p.reshape(-1, 1, p.shape[-1])
    return torch.nn.functional.conv1d(flat, ker, padding=half).reshape(p.shape)


def smoothed_power_loss(model: torch.Tensor, target: torch.Tensor, dft_length: int, width_bins: float = 1.5
                        ) -> torch.Tensor:
    """Relative squared error of :func:`smoothed_power`: a wide, sidelobe-free basin (coarse loss)."""
    a = smoothed_power(model, dft_length, width_bins=width_bins)
    b = smoothed_power(target, dft_length, width_bins=width_bins)
    return ((a - b) ** 2).sum(-1) / (b**2).sum(-1)


@dataclass
class RangeFit:
    range_m: torch.Tensor
    history: list[tuple[float, float]]  # (loss, range_m) per step


def fit_range_m(model: Callable[[torch.Tensor], torch.Tensor], target: torch.Tensor, range0_m, bin_m: float,
                dft_length: int, coarse_steps: int = 60, fine_steps: int = 60, lr_bins: float = 0.1) -> RangeFit:
    """Fit a range by gradient descent (Adam) on a float64 leaf tensor.

    ``model(range_m) -> spectrum`` must be differentiable (e.g. a level's ``tone_bins`` or a
    noise-free ``run_chunk``). Two stages: :func:`smoothed_power_loss` (``coarse_steps``, step
    ``lr_bins`` bins) pulls a start a few bins away into the main lobe, then :func:`coherent_loss`
    (``fine_steps``, steps decaying from ``lr_bins/5`` to 0) pins the sub-bin position.
    """
    r = torch.as_tensor(range0_m, dtype=torch.float64).detach().clone().reshape(-1).requires_grad_(True)
    history: list[tuple[float, float]] = []
    for stage, steps, lr in (("coarse", coarse_steps, lr_bins), ("fine", fine_steps, lr_bins / 5)):
        if steps <= 0:
            continue
        opt = torch.optim.Adam([r], lr=lr * bin_m)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps) if stage == "fine" else None
        for _ in range(steps):
            opt.zero_grad()
            y = model(r)
            loss = (smoothed_power_loss(y, target, dft_length) if stage == "coarse" else coherent_loss(y, target)).sum()
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            history.append((float(loss.detach()), float(r.detach()[0])))
    return RangeFit(r.detach(), history)
