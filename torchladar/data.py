"""Datasets for learning range estimators: batches simulated on the fly, and fixed test sets.

:class:`RangeDataset` is an :class:`~torch.utils.data.IterableDataset` that yields whole
batches, simulated on the configured device (``sim.device``) at any fidelity level, with the
input taken at any tap and the targets beside it::

    from torchladar.data import RangeDataset
    ds = RangeDataset.from_overrides(["sim.fidelity=beat", "receiver.detector=iq", "sim.pulses=1",
                                      "data.batch_size=256", "data.low=-5", "data.high=30"])
    loader = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)   # batches already
    for epoch in range(3):
        ds.set_epoch(epoch)
        for batch in loader: ...   # batch["x"], batch["range_m"], batch["output_snr_db"], ...

Overrides without the ``data.`` prefix compose the simulator's Hydra config
(:func:`torchladar.app.compose`); ``data.*`` keys set :class:`DataConfig` (typed: a misspelt
key or a wrong type is an error).

What a sample is. Each trial of a batch is its own scene: the range is uniform over the gate's
beat window (``data.range_margin_bins`` bins inside each end of ``(0, f_LPF2]``), and the
strength is uniform either in output SNR [dB] (``data.strength=output_snr_db``, mapped to input
power by inverting :func:`torchladar.budget.stretch_output_snr`: the linear receiver's output
SNR with the target on a bin centre after ``sim.pulses`` pulses) or in input power [dBm]
(``data.strength=input_power_dbm``). With ``data.present_probability < 1`` some trials hold no
target (input power 0). The batch is a dict:

==================  ==========================================================================
``x``               the input: a tap (``data.input``: ``mult``, ``presum_fft``, ``iq``, ... as the
                    level offers) ``(B, pulses, n)``, or ``spectrum``, the integrated range
                    spectrum ``(B, K)``; ``data.input_format=channels`` turns complex data into
                    real/imag channels ``(B, 2*pulses, n)``, ``magnitude`` into ``|x|``
``range_m``         true range [m] (float64)
``beat_bin``        true beat frequency in window bins (0 = the first window bin, 1/T Hz each)
``input_power_w``   input power [W]; ``output_snr_db``: the stretch-formula output SNR [dB]
                    (``-inf`` without a target)
``present``         a target is present; ``detected``: the classical threshold detector's decision
                    (:func:`torchladar.estimation.detect`, ``receiver.detection_pfa``)
``estimate_m``      the classical FFT-peak estimate (``receiver.estimator``), when ``data.estimate``
``spectrum``        the integrated range spectrum ``(B, K)``, when ``data.spectrum``
``index``           the sample's global index in the epoch (``batch * batch_size + row``)
==================  ==========================================================================

Multi-echo labels. With ``data.targets`` = n > 1 each sample holds up to n point targets, each
present with ``data.present_probability``, its range uniform over the window, its strength drawn
as one target's above and its phase uniform in ``[0, 2*pi)``: a multi-target
:class:`~torchladar.scene.Scene` ``(B, n)`` per batch, their fields added at the photodiode
(the levels of :data:`torchladar.validation.MULTI_TARGET_LEVELS`, and beat for the I/Q receiver;
the others are refused by name). ``range_m``, ``beat_bin`` and ``detected`` give way to
``(B, n)`` columns: ``ranges_m`` and ``beat_bins`` (NaN where the target is absent),
``present``, ``input_power_w`` and ``output_snr_db`` (each target's stretch-formula SNR with the
shot noise of all the sample's targets; -inf where absent); ``data.echo_map`` adds ``echo_map``
``(B, K)``, 1 at each present target's nearest window bin, or with ``data.label_sigma_bins`` = s > 0
the largest of the targets' Gaussians ``exp(-(k - b)**2 / (2*s**2))`` (:func:`echo_map`), for
detection as segmentation. ``estimate_m`` stays the classical single-peak estimate. With
``data.targets`` = 1 (the default) the batches are bitwise those of one target.

Reproducibility. Batch ``b`` of epoch ``e`` is a pure function of ``(data.seed, e, b)``: its
scene draws come from ``numpy.random.SeedSequence(data.seed, spawn_key=(e, b))`` and its noise
from ``sim.seed`` set to a 63-bit value derived from the same sequence (the simulator seeds
each trial from ``(sim.seed, trial)``, :mod:`torchladar.rng`). A DataLoader worker ``w`` of
``W`` produces the batches ``b = w, w + W, w + 2W, ...``; the loader takes one batch from each
worker in turn, so the stream is batch 0, 1, 2, ... whatever ``num_workers`` is: the same batches
in the same order as ``num_workers=0``, none duplicated, none missing. The worker id is
deliberately *not* part of the seed: that would make the data depend on the worker count.
Call :meth:`RangeDataset.set_epoch` before each epoch (as with ``DistributedSampler``): the
epoch is in shared memory (:mod:`torchladar.epochs`), so persistent workers see it too.
CUDA and CPU generators differ: a dataset is reproducible per device type.

A fixed test set: :func:`write_dataset` saves batches to a ``.pt`` file with the composed
config (a dict and its YAML); :class:`SavedRangeDataset` reads it back as a map-style dataset.

``python -m benchmarks.data_throughput`` (from the repository root) measures the generation
throughput per fidelity level and eager against ``torch.compile`` (docs/ml.md).
"""

from __future__ import annotations

import copy
import logging
import math
import numbers
from contextlib import contextmanager
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import torch
from omegaconf import OmegaConf
from torch.utils.data import Dataset, get_worker_info

from torchladar.budget import beat_frequency_hz, stretch_output_snr
from torchladar.scene import Scene
from torchladar.config import ConfigError
from torchladar.epochs import EpochDataset, whole_number
from torchladar.validation import check_taps, validate, validate_targets
from torchladar.impairments import incoherent_modes
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import detect, detected, estimate_range_m, trial_levels
from torchladar.photodetector import (HYBRID_SPLIT, is_homodyne, lo_noise_options, photodiode_noise_psd_a2_hz,
                                      quadrature_noise)
from torchladar.units import db_to_ratio, dbm_to_watts, ratio_to_db
from torchladar.waveform import chirp_rate_hz_s

STRENGTHS = ("output_snr_db", "input_power_dbm")
INPUT_FORMATS = ("complex", "channels", "magnitude")


@dataclass
class DataConfig:
    """How a :class:`RangeDataset` draws its samples (``data.*`` overrides)."""

    batch_size: int = 64
    batches_per_epoch: int = 100
    seed: int = 0
    input: str = "mult"  # a tap of the level, or "spectrum" (the integrated range spectrum)
    input_format: str = "complex"  # complex | channels (real/imag) | magnitude
    strength: str = "output_snr_db"  # output_snr_db | input_power_dbm: what is uniform in [low, high]
    low: float = -5.0
    high: float = 30.0
    range_margin_bins: float = 2.0  # keep the beat this many bins inside each end of (0, f_LPF2]
    present_probability: float = 1.0
    estimate: bool = True  # add the classical FFT-peak estimate (receiver.estimator)
    spectrum: bool = False  # add the integrated range spectrum as "spectrum" (B, K) beside x
    max_chunk_trials: int = 256  # trials per level call (memory)
    # up to this many point targets per sample (each present with present_probability); > 1: the
    # multi-echo labels ranges_m, beat_bins, present, output_snr_db (B, targets) (see the module docstring)
    targets: int = 1
    echo_map: bool = False  # targets > 1: add a per-bin label map "echo_map" (B, K)
    label_sigma_bins: float = 0.0  # echo_map: 0 marks each target's nearest bin; > 0 a Gaussian this wide [bins]

    def check(self) -> None:
        def bad(key, value, allowed):
            raise ValueError(f"data.{key} = {value!r} is invalid: {allowed}")

        for key in ("batch_size", "batches_per_epoch", "seed", "max_chunk_trials", "targets"):
            value = getattr(self, key)  # a DataConfig built in Python is not type-checked
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                bad(key, value, "must be an integer")
        if self.batch_size < 1:
            bad("batch_size", self.batch_size, "must be >= 1")
        if self.batches_per_epoch < 1:
            bad("batches_per_epoch", self.batches_per_epoch, "must be >= 1")
        if self.seed < 0:
            bad("seed", self.seed, "must be >= 0")
        if self.strength not in STRENGTHS:
            bad("strength", self.strength, f"use one of {', '.join(STRENGTHS)}")
        if self.input_format not in INPUT_FORMATS:
            bad("input_format", self.input_format, f"use one of {', '.join(INPUT_FORMATS)}")
        for key in ("low", "high"):
            if not math.isfinite(getattr(self, key)):
                bad(key, getattr(self, key), "must be finite (an output SNR in dB or an input power in dBm)")
        if not self.low <= self.high:
            bad("low", self.low, f"must be <= data.high = {self.high}")
        if not 0.0 <= self.present_probability <= 1.0:
            bad("present_probability", self.present_probability, "must be in [0, 1]")
        if not self.range_margin_bins >= 0:  # NaN too
            bad("range_margin_bins", self.range_margin_bins, "must be >= 0")
        if self.max_chunk_trials < 1:
            bad("max_chunk_trials", self.max_chunk_trials, "must be >= 1")
        if self.targets < 1:
            bad("targets", self.targets, "must be >= 1")
        if not self.label_sigma_bins >= 0:  # NaN too
            bad("label_sigma_bins", self.label_sigma_bins, "must be >= 0")
        if self.echo_map and self.targets < 2:
            bad("echo_map", self.echo_map, "is the multi-echo label map: set data.targets >= 2")


def data_config(overrides: Sequence[str] = (), **values) -> DataConfig:
    """A :class:`DataConfig` from ``key=value`` overrides (with or without ``data.``) and keywords,
    type-checked by OmegaConf's structured config."""
    schema = OmegaConf.structured(DataConfig)
    dotlist = [o[len("data."):] if o.startswith("data.") else o for o in overrides]
    merged = OmegaConf.merge(schema, OmegaConf.from_dotlist(dotlist), values)
    dc = DataConfig(**OmegaConf.to_container(merged))
    dc.check()
    return dc


# ----------------------------------------------------------------------------- scene mapping


def _stretch_terms(cfg: Any) -> tuple[float, float, float]:
    """``kappa, S0, S1`` with ``SNR_out(P) = kappa*P/(S0 + S1*P)`` (stretch formula, exact in P)."""
    s, sim = cfg.system, cfg.sim
    pol = math.cos(s.polarization_angle_rad / 2)
    # A0**2/2 per W of P_in; an RF amplifier's gain multiplies the noise as well, so it cancels
    if_power_per_w = 2 * s.responsivity_a_w**2 * pol**2 * s.lo_power_w
    nf = s.rf_amplifier_noise_figure_db if s.rf_amplifier else None
    homodyne = is_homodyne(s)  # I + jQ: A0/2 and one quadrature's noise referred to the complex envelope
    model = quadrature_noise(photodiode_noise_psd_a2_hz) if homodyne else photodiode_noise_psd_a2_hz
    if homodyne:
        if_power_per_w = if_power_per_w * HYBRID_SPLIT**2

    def psd(p):
        return float(model(
            s.responsivity_a_w, s.nep_w_rthz, s.lo_power_w, torch.tensor(p, dtype=torch.float64), s.dark_current_a,
            thermal=sim.thermal_noise, shot=sim.shot_noise, amplifier_noise_figure_db=nf,
            load_resistance_ohm=s.load_resistance_ohm, **lo_noise_options(s, cfg.receiver)))

    s0, s1 = psd(0.0), psd(1.0) - psd(0.0)
    kappa = float(stretch_output_snr(if_power_per_w / s.receiver_bandwidth_hz, s.receiver_bandwidth_hz,
                                     s.pulse_length_s, s.modulation_index, sim.pulses, s.modulation))
    return kappa, s0, s1


def output_snr_for_power(cfg: Any, power_w, total_w=None) -> torch.Tensor:
    """The stretch-formula output SNR (ratio) of input powers ``power_w`` [W] (float64 tensor);
    ``total_w``: the received power whose shot noise adds (several targets: all of theirs;
    default ``power_w``)."""
    kappa, s0, s1 = _stretch_terms(cfg)
    p = torch.as_tensor(power_w, dtype=torch.float64)
    den = s0 + s1 * (p if total_w is None else torch.as_tensor(total_w, dtype=torch.float64))
    return torch.where(den > 0, kappa * p / torch.where(den > 0, den, torch.ones_like(den)),
                       torch.full_like(p, math.inf))


def power_for_output_snr(cfg: Any, snr) -> torch.Tensor:
    """The input power [W] whose stretch-formula output SNR is ``snr`` (ratio): the inverse of
    :func:`output_snr_for_power` (``P = snr*S0/(kappa - snr*S1)``; S1 is the shot noise of P_in)."""
    kappa, s0, s1 = _stretch_terms(cfg)
    snr = torch.as_tensor(snr, dtype=torch.float64)
    if s0 == 0:
        raise ValueError("an output SNR cannot be set without receiver noise (sim.thermal_noise and "
                         "sim.shot_noise are both off): use data.strength=input_power_dbm")
    den = kappa - snr * s1
    if torch.any(den <= 0):
        raise ValueError(f"output SNR up to {float(ratio_to_db(snr.max())):.3g} dB is beyond the shot-noise limit "
                         f"{float(ratio_to_db(torch.tensor(kappa / s1))):.3g} dB of this system")
    return snr * s0 / den


def beat_window_m(cfg: Any, margin_bins: float = 2.0) -> tuple[float, float]:
    """The ranges whose beat lies ``margin_bins`` bins inside each end of ``(0, f_LPF2]``."""
    s = cfg.system
    k = chirp_rate_hz_s(s)
    lo, hi = margin_bins / s.pulse_length_s, s.lpf2_hz - margin_bins / s.pulse_length_s
    if not lo < hi:
        raise ValueError(f"data.range_margin_bins = {margin_bins} leaves no beat window")
    to_m = lambda f: cfg.scene.gate_m + SPEED_OF_LIGHT_M_S * f / (2 * k)  # noqa: E731
    return to_m(lo), to_m(hi)


def batch_seeds(seed: int, epoch: int, batch: int) -> tuple[np.random.Generator, int]:
    """The scene generator and the simulator's ``sim.seed`` of one batch (a pure function)."""
    scene_ss, noise_ss = np.random.SeedSequence(int(seed), spawn_key=(int(epoch), int(batch))).spawn(2)
    sim_seed = int(noise_ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))  # 63 bits, >= 0
    return np.random.default_rng(scene_ss), sim_seed


def as_channels(x: torch.Tensor) -> torch.Tensor:
    """Complex ``(B, P, n)`` -> real ``(B, 2P, n)`` (real parts, then imaginary); real unchanged;
    a ``(B, n)`` input gets a channel axis first."""
    if x.dim() == 2:
        x = x.unsqueeze(1)
    return torch.cat([x.real, x.imag], dim=1) if x.is_complex() else x


# ------------------------------------------------------------------------------- the dataset


class RangeDataset(EpochDataset):
    """Simulated batches on the fly; see the module docstring for what a batch holds."""

    def __init__(self, cfg: Any, data: DataConfig | None = None):
        super().__init__()
        validate(cfg)
        self.cfg = copy.deepcopy(cfg)
        self.data = data or DataConfig()
        self.data.check()
        if self.cfg.sim.fidelity in ("budget", "auto"):
            raise ValueError(f"sim.fidelity = {self.cfg.sim.fidelity!r} is invalid for a dataset: use "
                             "passband, if, baseband or beat (a dataset needs a fixed level with signals)")
        if self.cfg.sim.fidelity == "rician":  # every sample its own range: a distinct scene each
            raise ValueError("sim.fidelity = 'rician' is invalid for a dataset: it computes each distinct scene's mean "
                             "and noise profile once (about 0.1 s), and every sample has a range of its own; use "
                             "baseband (exact for the envelope receiver) or beat (the I/Q receiver's exact level)")
        self.cfg.sim.trials = self.data.batch_size
        self.cfg.sim.taps = []
        if self.data.strength == "output_snr_db":  # the strongest label mapped to a power now, not in a worker later
            try:
                power_for_output_snr(self.cfg, db_to_ratio(torch.tensor(self.data.high, dtype=torch.float64)))
            except ValueError as err:
                raise ValueError(f"data.high = {self.data.high!r} dB is invalid for data.strength=output_snr_db: "
                                 f"{err}") from None
        self.range_window_m = beat_window_m(self.cfg, self.data.range_margin_bins)
        from torchladar.simulator import Simulator  # noqa: PLC0415 - a light import cycle guard

        self._warned: set[str] = set()  # the simulators' warnings so far: each is logged once (_warnings_once)
        with _warnings_once(self._warned):
            probe = Simulator.from_config(self.cfg, input_power_w=1e-12)  # checks the tap against the level
        self.window_first_bin = probe.setup.window_bins.start
        self.window_bins = len(probe.setup.window_bins)
        if self.data.input != "spectrum":
            check_taps((self.data.input,), probe.fidelity, self.cfg.receiver.detector)
        validate_targets(self.cfg, probe.fidelity, self.data.targets)  # several: the levels that sum them
        window = getattr(self.cfg.system, "processing_window_s", None)
        if window is not None:  # the labels' bins and the strength mapping take the whole pulse as the window
            raise ConfigError(f"system.processing_window_s = {window!r} is not supported by torchladar.data: its "
                              "labels and SNR mapping take the whole pulse as the processed window (use null)")
        if self.cfg.system.chirp_direction == "up_down":  # a sample is one spectrum; the pair makes two
            raise ConfigError("system.chirp_direction = 'up_down' is not supported by torchladar.data: a sample's "
                              "input, estimate and detection are one chirp direction's spectrum (use up or down)")
        if incoherent_modes(self.cfg.system) > 1 and self.data.input != "spectrum":
            raise ConfigError(f"data.input = {self.data.input!r} is invalid for a receiver of "
                              f"{incoherent_modes(self.cfg.system)} modes combined in power: a tap is one mode's "
                              "signal, the spectrum the modes' combination; use data.input=spectrum")
        self.input_rate_hz = (1.0 / self.cfg.system.pulse_length_s if self.data.input == "spectrum"
                              else probe.level.tap_rate_hz(self.data.input))
        self.device = probe.device
        self.dft_length = probe.level.dft_length  # of the range spectrum (the estimators' N)

    @classmethod
    def from_overrides(cls, overrides: Sequence[str] = ()) -> "RangeDataset":
        """``data.*`` overrides set :class:`DataConfig`; the others compose the simulator's config."""
        from torchladar.app import compose  # noqa: PLC0415

        data = [o for o in overrides if o.startswith("data.")]
        return cls(compose([o for o in overrides if not o.startswith("data.")]), data_config(data))

    def __len__(self) -> int:
        return self.data.batches_per_epoch

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        for b in range(worker, self.data.batches_per_epoch, workers):
            yield self.batch(b, self.epoch)

    # ------------------------------------------------------------------------------ one batch

    def draw_scene(self, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """Ranges, powers and presence of one batch (float64 CPU tensors)."""
        d, B = self.data, self.data.batch_size
        lo, hi = self.range_window_m
        # the draw order is fixed (ranges, strengths, presence), so a batch does not depend on options
        u_range, u_strength, u_present = rng.random(B), rng.random(B), rng.random(B)
        range_m = torch.from_numpy(lo + (hi - lo) * u_range)
        value = torch.from_numpy(d.low + (d.high - d.low) * u_strength)
        present = torch.from_numpy(u_present < d.present_probability)
        if d.strength == "output_snr_db":
            power = power_for_output_snr(self.cfg, db_to_ratio(value))
        else:
            power = dbm_to_watts(value).to(torch.float64)
        power = torch.where(present, power, torch.zeros_like(power))
        snr = output_snr_for_power(self.cfg, power)
        snr_db = torch.where(snr > 0, ratio_to_db(torch.where(snr > 0, snr, torch.ones_like(snr))),
                             torch.full_like(snr, -math.inf))
        return {"range_m": range_m, "input_power_w": power, "output_snr_db": snr_db, "present": present}

    def draw_echoes(self, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """``data.targets`` = n > 1: ranges, powers, presence and phases of one batch's n targets
        per sample, ``(B, n)`` float64 CPU tensors (draw order fixed: ranges, strengths,
        presence, phases). Each target's range is uniform over the window and its strength as
        :meth:`draw_scene`'s (drawn as if alone); an absent target has power 0. The output SNR
        label of each target counts the shot noise of all of the sample's targets."""
        d, B, n = self.data, self.data.batch_size, self.data.targets
        lo, hi = self.range_window_m
        u_range, u_strength, u_present, u_phase = (rng.random((B, n)) for _ in range(4))
        range_m = torch.from_numpy(lo + (hi - lo) * u_range)
        value = torch.from_numpy(d.low + (d.high - d.low) * u_strength)
        present = torch.from_numpy(u_present < d.present_probability)
        power = (power_for_output_snr(self.cfg, db_to_ratio(value)) if d.strength == "output_snr_db"
                 else dbm_to_watts(value).to(torch.float64))
        power = torch.where(present, power, torch.zeros_like(power))
        snr = output_snr_for_power(self.cfg, power, power.sum(-1, keepdim=True))
        snr_db = torch.where(snr > 0, ratio_to_db(torch.where(snr > 0, snr, torch.ones_like(snr))),
                             torch.full_like(snr, -math.inf))
        return {"range_m": range_m, "input_power_w": power, "output_snr_db": snr_db, "present": present,
                "phase_rad": torch.from_numpy(2 * math.pi * u_phase)}

    def batch(self, index: int, epoch: int = 0) -> dict[str, torch.Tensor]:
        """Batch ``index`` of ``epoch`` (a pure function of ``(data.seed, epoch, index)``)."""
        from torchladar.simulator import Simulator  # noqa: PLC0415

        index, epoch = whole_number(index, "batch index"), whole_number(epoch, "epoch")
        d, B = self.data, self.data.batch_size
        rng, sim_seed = batch_seeds(d.seed, epoch, index)
        several = d.targets > 1
        truth = self.draw_echoes(rng) if several else self.draw_scene(rng)
        cfg = self.cfg
        cfg.sim.seed = sim_seed  # the private copy: every batch sets its own
        with _warnings_once(self._warned):  # a level's validity warning is the same batch after batch
            if several:  # a scene of (B, n) targets, each trial its own phases
                sim = Simulator(cfg, Scene(truth["range_m"], cfg.scene.gate_m, truth["input_power_w"],
                                           truth["phase_rad"]))
            else:
                sim = Simulator.from_config(cfg, range_m=truth["range_m"], input_power_w=truth["input_power_w"])
        want = () if d.input == "spectrum" else (d.input,)
        spectra, parts = [], []
        with torch.no_grad():
            for a in range(0, B, d.max_chunk_trials):
                y, taps = sim.run_chunk(range(a, min(a + d.max_chunk_trials, B)), want)  # every mode
                spectra.append(y)
                if want:
                    parts.append(taps[d.input])
        Y = torch.cat(spectra)
        x = Y if d.input == "spectrum" else torch.cat(parts)
        if d.input_format == "channels":
            x = as_channels(x)
        elif d.input_format == "magnitude":
            x = x.abs()
        s = cfg.system
        k = chirp_rate_hz_s(s)
        beat_bin = beat_frequency_hz(truth["range_m"], k, cfg.scene.gate_m) * s.pulse_length_s - self.window_first_bin
        dev = self.device
        su = sim.level.setup
        if several:
            # no "detected": the classical detector's noise floor would hold the other targets' powers
            out = {"x": x, **{key: v.to(dev) for key, v in self.echo_labels(truth, beat_bin).items()}}
        else:
            out = {"x": x, "range_m": truth["range_m"].to(dev), "beat_bin": beat_bin.to(dev),
                   "input_power_w": truth["input_power_w"].to(dev), "output_snr_db": truth["output_snr_db"].to(dev),
                   "present": truth["present"].to(dev)}
            true_idx = torch.round(beat_bin).long().clamp(0, self.window_bins - 1).to(Y.device)
            if su.range_window is None:
                out["detected"] = detect(Y, true_idx, cfg.receiver.detection_pfa).to(dev)
            else:  # the detector's factor for the window's correlated bins (torchladar.readout.detection_threshold)
                from torchladar.readout import detection_threshold

                out["detected"] = detected(trial_levels(Y, true_idx), true_idx, detection_threshold(su)).to(dev)
        if d.estimate:
            out["estimate_m"] = estimate_range_m(Y, self.window_first_bin, 1 / s.pulse_length_s, k, cfg.scene.gate_m,
                                                 cfg.receiver.estimator, sim.level.dft_length, su.range_window).to(dev)
        if d.spectrum:
            out["spectrum"] = Y
        out["index"] = torch.arange(index * B, (index + 1) * B, device=dev)
        return out

    def echo_labels(self, truth: dict[str, torch.Tensor], beat_bin: torch.Tensor) -> dict[str, torch.Tensor]:
        """The multi-echo labels of a batch (``data.targets`` > 1), ``(B, n)`` each: ``ranges_m`` and
        ``beat_bins`` (NaN where a target is absent), ``present``, ``input_power_w``,
        ``output_snr_db`` (-inf where absent); with ``data.echo_map`` the per-bin map ``echo_map``
        ``(B, K)`` (:func:`echo_map`)."""
        present = truth["present"]
        nan = torch.full_like(beat_bin, math.nan)
        out = {"ranges_m": torch.where(present, truth["range_m"], nan), "beat_bins": torch.where(present, beat_bin, nan),
               "present": present, "input_power_w": truth["input_power_w"], "output_snr_db": truth["output_snr_db"]}
        if self.data.echo_map:
            out["echo_map"] = echo_map(out["beat_bins"], self.window_bins, self.data.label_sigma_bins)
        return out


@contextmanager
def _warnings_once(seen: set[str]):
    """Drop the warnings of the ``torchladar`` logger already in ``seen`` (and add the new ones): a
    dataset builds a simulator per batch, and would repeat its level's warning in every batch."""
    logger = logging.getLogger("torchladar")

    def once(record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        text = record.getMessage()
        new = text not in seen
        seen.add(text)
        return new

    logger.addFilter(once)
    try:
        yield
    finally:
        logger.removeFilter(once)


def echo_map(beat_bins: torch.Tensor, bins: int, sigma_bins: float = 0.0) -> torch.Tensor:
    """A per-bin label map ``(B, bins)`` float32 of targets at fractional window bins
    ``beat_bins`` ``(B, n)`` (NaN: absent): 1 at each target's nearest bin (``sigma_bins`` 0), or
    the largest of the targets' Gaussians ``exp(-(k - b)**2 / (2*sigma**2))`` over the bins ``k``."""
    k = torch.arange(bins, dtype=torch.float64)
    there = ~torch.isnan(beat_bins)
    b = torch.where(there, beat_bins, torch.zeros_like(beat_bins)).unsqueeze(-1)  # (B, n, 1)
    if sigma_bins > 0:
        each = torch.exp(-(k - b).square() / (2 * sigma_bins**2))
    else:
        each = (k == torch.round(b).clamp(0, bins - 1)).double()
    return (each * there.unsqueeze(-1)).amax(-2).float()


# --------------------------------------------------------------------------- fixed test sets

FORMAT_VERSION = 1


def write_dataset(path: str | Path, dataset: RangeDataset, batches: int | None = None, epoch: int = 0) -> Path:
    """Simulate ``batches`` (default ``data.batches_per_epoch``) batches of ``epoch`` and save them
    to ``path`` (``torch.save``: the tensors on the CPU, the composed config as a dict and as YAML,
    the :class:`DataConfig`)."""
    path = Path(path)
    n = dataset.data.batches_per_epoch if batches is None else int(batches)
    if n < 1:
        raise ValueError(f"batches = {batches} is invalid: a saved data set holds at least one batch")
    parts: dict[str, list[torch.Tensor]] = {}
    for b in range(n):
        for k, v in dataset.batch(b, epoch).items():
            parts.setdefault(k, []).append(v.cpu())
    cfg = copy.deepcopy(dataset.cfg)
    cfg.sim.seed = 0  # per batch in the data; the base seed is data.seed
    payload = {
        "format": FORMAT_VERSION,
        "tensors": {k: torch.cat(v) for k, v in parts.items()},
        "config": OmegaConf.to_container(cfg, resolve=True),
        "config_yaml": OmegaConf.to_yaml(cfg),
        "data": asdict(dataset.data),
        "epoch": int(epoch),
        "batches": n,
        "input_rate_hz": float(dataset.input_rate_hz),
        "torch": str(torch.__version__),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


class SavedRangeDataset(Dataset):
    """A test set written by :func:`write_dataset`, as a map-style dataset of single samples.

    ``ds[i]`` is a dict of the sample's tensors (``x``, ``range_m``, ...); ``ds.tensors`` holds
    the whole columns, ``ds.config`` the simulator's config (a DictConfig), ``ds.data`` the
    :class:`DataConfig`.
    """

    def __init__(self, path: str | Path, map_location: str | torch.device = "cpu"):
        try:
            payload = torch.load(Path(path), map_location=map_location, weights_only=True)
        except FileNotFoundError:
            raise
        except Exception as err:  # noqa: BLE001 - any unreadable file: say what was expected
            raise ValueError(f"{path} is not a torchladar data set (written by torchladar.data.write_dataset): "
                             f"torch.load failed ({type(err).__name__}: {str(err).splitlines()[0][:200]})") from err
        if not isinstance(payload, dict) or "tensors" not in payload:
            raise ValueError(f"{path} is not a torchladar data set (written by torchladar.data.write_dataset): it "
                             f"holds a {type(payload).__name__}{' without tensors' if isinstance(payload, dict) else ''}")
        if payload.get("format") != FORMAT_VERSION:
            raise ValueError(f"{path}: unknown dataset format {payload.get('format')!r}")
        self.tensors: dict[str, torch.Tensor] = payload["tensors"]
        self.config = OmegaConf.create(payload["config"])
        saved = payload["data"]
        self.data = DataConfig(**{f.name: saved[f.name] for f in fields(DataConfig) if f.name in saved})
        self.meta = {k: payload[k] for k in ("epoch", "batches", "input_rate_hz", "torch")}
        self._n = len(self.tensors["index"])

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[i] for k, v in self.tensors.items()}
