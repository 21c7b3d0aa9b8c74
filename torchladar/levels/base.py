"""The one interface every fidelity level implements, and what the simulator calls on it.

A level is an :class:`~torch.nn.Module` built from a :class:`~torchladar.levels.common.Setup`
(the validated configuration and scene, with the quantities derived from them). Its masks,
responses and reference chirps are non-persistent buffers, so ``level.to(device)`` moves them and
``state_dict()`` holds no derived state. The simulator (:mod:`torchladar.simulator`) knows a level
only through this class:

=====================  ===========================================================================
member                 what the simulator uses it for
=====================  ===========================================================================
``name``               the ``sim.fidelity`` value (``results.json``: ``simulation.fidelity``)
``tap_names``          the intermediate signals ``sim.taps`` may ask for
``dft_length``         the length of the DFT the range window was cut from (the estimators' N)
``receiver``           the :class:`~torchladar.receiver.Receiver` it runs (``None``: no sampled chain)
``splittable_pulses``  whether a trial's pulses may run in chunks (memory budget)
``bytes_per_trial``    the working set of one trial of ``p`` pulses [bytes] (chunk sizes)
``run_chunk``          integrated range-window spectra ``(trials, K)`` and the requested taps
``tap_rate_hz``        the sample rate of a tap (figures)
``plan``               the stages that will run (printed, saved as ``simulation.stages``)
=====================  ===========================================================================
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import torch
from torch import nn

from torchladar.levels.common import Setup, sampled_bytes_per_trial
from torchladar.levels.scene_cache import get_or_make


class Level(nn.Module, ABC):
    """A way to compute the configured scene's integrated range spectra (one chirp direction)."""

    name: ClassVar[str]
    tap_names: tuple[str, ...] = ()
    #: the down chirp's conjugated I/Q signal (stages.Dechirp) conjugates the pulse-to-pulse
    #: carrier phase too, so its range-Doppler map is mirrored in Doppler (the sampled chains)
    mirrors_pulse_phase: ClassVar[bool] = True
    dft_length: int
    receiver: nn.Module | None

    def __init__(self, setup: Setup):
        super().__init__()
        self.setup = setup
        self.receiver = None  # a sampled level's chain replaces it (a submodule)

    @classmethod
    @abstractmethod
    def available_taps(cls, detector: str) -> tuple[str, ...]:
        """The taps this level has for ``receiver.detector`` (``detector``); ``sim.taps`` is
        checked against them before the level is built (:func:`~torchladar.validation.validate_run`)."""

    @property
    def splittable_pulses(self) -> bool:
        """A trial's pulses can be computed in chunks (per-pulse random streams)."""
        return True

    @abstractmethod
    def bytes_per_trial(self, pulses: int) -> float:
        """Working set of one trial of ``pulses`` pulses [bytes] (affine in ``pulses``)."""

    @abstractmethod
    def run_chunk(self, trials: range, want=(), pulses: int | range | None = None
                  ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Integrated range-window spectra ``(len(trials), K)`` (``(1, K)`` when noise-free) and taps.

        ``pulses``: a range of the run's pulses, the first ``n``, or ``None`` for all of this
        level's pulses; the random streams depend only on the trial and pulse indices.
        """

    @abstractmethod
    def tap_rate_hz(self, tap: str) -> float:
        """Sample rate of a tap [Hz] (for ``presum_fft``: its bin spacing 1/T)."""

    @abstractmethod
    def plan(self) -> list[dict[str, Any]]:
        """The stages that run: ``stage``, ``domain``, ``rate_hz``, ``shape``, ``dtype``, ``note``."""

    def validity(self) -> dict[str, Any]:
        """What the level's model is and how exact it is for this scene (``simulation.validity``)."""
        return {}

    def cached(self, name: str, make, across_runs: bool = False, seeded: bool = False):
        """``make()`` for a scene that is the same in every trial chunk, computed once and kept (a
        tensor as a non-persistent buffer). Recomputed on every call for a per-trial scene, and
        while autograd records (``Simulator.run`` does not; a differentiable caller gets a fresh
        graph each call, so nothing needs resetting between backward passes).

        ``across_runs``: kept for the later runs of the same scene in this process too
        (:mod:`~torchladar.levels.scene_cache`: any ``sim.seed`` and ``sim.trials``; ``seeded``:
        this seed only, for a value drawn from a random stream)."""
        if self.setup.scene.per_trial or torch.is_grad_enabled():
            return make()
        value = getattr(self, name, None)
        if value is None:
            key = self.setup.scene_key if across_runs else None
            if key is not None:
                seed = self.setup.sim.seed if seeded else None
                value = get_or_make((type(self).__name__, name, seed, key), make)
            else:
                value = make()
            if isinstance(value, torch.Tensor):
                self.register_buffer(name, value, persistent=False)
            else:
                setattr(self, name, value)
        return value


class SampledLevel(Level):
    """A level that samples the signal through the receiver chain (passband, if, baseband):
    ``n`` samples per pulse at ``sample_rate_hz``."""

    n: int
    sample_rate_hz: float

    def bytes_per_trial(self, pulses: int) -> float:
        return sampled_bytes_per_trial(self.setup, self.n, pulses)

    @classmethod
    def exact_window_mean(cls, setup) -> torch.Tensor:
        """The range-window bins (normalised by n, as the fast levels' ``tone_bins``) of this level
        run noise-free for one pulse in float64, ``(1, K)`` complex128: the exact mean of a steady
        scene (:mod:`~torchladar.levels.exact_mean`). Without the ADC (``receiver.adc_bits``): the
        noise dithers the quantiser, whose mean output is then the input's; quantising the noise-free
        signal would add distortion the noisy run does not have. Without the range window
        (``receiver.window``): the levels apply it to their mean and noise together."""
        with torch.no_grad():
            level = cls(setup.noiseless_copy())
            if level.receiver.adc is not None:
                level.receiver.back.pop("adc")
            level.receiver.window = None  # the fast levels window their bins themselves
            y, _ = level.run_chunk(range(0, 1), pulses=1)
        return y.to(torch.complex128)

    @classmethod
    def cached_window_mean(cls, level) -> torch.Tensor:
        """:meth:`exact_window_mean` of a fast level's setup, computed once per scene and kept
        (:meth:`Level.cached`, across runs), whether autograd records or not: the scene is steady
        and the mean is not differentiated (the budget level asks for it outside ``Simulator.run``)."""
        with torch.no_grad():
            return level.cached(f"exact_mean_{cls.__name__}_cache", lambda: cls.exact_window_mean(level.setup),
                                across_runs=True)
