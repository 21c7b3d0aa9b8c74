"""The receiver: the thesis's envelope-detector chain, and a linear I/Q chain beside it.

Envelope (``detector="envelope"``, thesis sections 4.2-2 and 5.3)::

    z --photoreceiver--> [rf_amplifier] --bpf1--> z_filt --upconverter--> z3gig --bpf2--> z3g_filt
      --detector |.|--> rect_z3gbp --lpf1--> rect_z3gfilt --[resample]--> --mean_removal-->
      --dechirp x m(t)--> mult --lpf2--> [adc] --range_spectrum--> presum_fft --[window]--> --integration--> Y

I/Q (``detector="iq"``)::

    z --photoreceiver--> [rf_amplifier] --bpf1--> z_filt --iq_demodulator--> iq
      --dechirp x exp(+j*2*pi*phase(t))--> mult --lpf2--> [adc] --range_spectrum--> presum_fft
      --[window]--> --integration--> Y

``[adc]``: with ``receiver.adc_bits`` set, an :class:`~torchladar.stages.ADC` after LPF2 (resample to
its rate, quantise; docs/physics.md, section 7), appended by :func:`build_receiver`; none by default.
``[window]``: with ``receiver.window`` other than ``rect``, the range window on each pulse's bins
(:class:`~torchladar.windows.RangeWindow`, a short convolution of the bins); none by default.

The front end (photoreceiver, amplifier, BPF1) is linear, so the simulator runs it once on the
deterministic float64 photocurrent and adds the noise after it (:meth:`Receiver.front_end`);
``forward`` runs the whole chain on any photocurrent.

Taps: any stage output can be kept by name (the thesis's names where it has them); only the
requested taps are materialised. ``resample`` (to ``dechirp_rate_hz``) is exact: the LPF1
output (or the complex envelope) is band-limited below the new Nyquist frequency, and the
new rate holds the dechirp product without aliasing, except for the spectral tails of the
time-limited reference chirp (measured 115 dB (envelope) and 91 dB (iq) below the range
peak; ``tests/test_chain.py``).
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping

import torch
from torch import nn

from torchladar.photodetector import is_homodyne
from torchladar.signal import Signal
from torchladar.stages import (
    ADC, BandFilter, Dechirp, Gain, IQDemodulator, LinearDetector, MeanRemoval, Mixer, PulseIntegration,
    RangeSpectrum, Resampler,
)
from torchladar.waveform import (ChirpNonlinearity, chirp_rate_hz_s, chirp_stop_hz, reference_nonlinearity,
                                 window_start_s)
from torchladar.windows import RangeWindow, range_window

#: taps of the scene/photodetector (``y_ret``, ``y_LO``, ``za``) and of the receiver
TAP_NAMES = ("y_ret", "y_LO", "za", "z", "z_filt", "z3gig", "z3g_filt", "rect_z3gbp",
             "rect_z3gfilt", "iq", "mult", "presum_fft")
ENVELOPE_TAPS = ("z", "z_filt", "z3gig", "z3g_filt", "rect_z3gbp", "rect_z3gfilt", "mult", "presum_fft")
IQ_TAPS = ("z", "z_filt", "iq", "mult", "presum_fft")


def dechirp_rate_hz(sample_rate_hz: float, n: int, content_hz: float, chirp_stop_hz: float) -> float:
    """The lowest rate ``fs/D`` (D a divisor of n) with ``fs/D >= 2*(content + chirp_stop)``.

    ``content_hz`` is the highest frequency of the signal entering the dechirp; the product
    with the chirp then reaches ``content + chirp_stop``, below the new Nyquist frequency.
    """
    need = 2.0 * (content_hz + chirp_stop_hz)
    best = 1
    for d in range(1, n + 1):
        if sample_rate_hz / d < need:
            break
        if n % d == 0:
            best = d
    return sample_rate_hz / best


def dechirp_content_hz(system: Any, detector: str) -> float:
    """The highest frequency of the signal entering the dechirp [Hz]: LPF1's edge after the
    envelope detector; the IF band's widest offset from f_IF after the I/Q demodulator; homodyne
    (``f_IF = 0``), the top of I and Q's band, the photoreceiver's or the homodyne band-pass's."""
    s = system
    if detector == "envelope":
        return s.lpf1_hz
    if is_homodyne(s):
        return min(s.homodyne_filter_high_hz, s.receiver_bandwidth_hz)
    hi = min(s.bpf1_high_hz, s.receiver_bandwidth_hz)
    return max(abs(s.bpf1_low_hz - s.if_offset_hz), abs(hi - s.if_offset_hz))


def build_receiver(cfg: Any, *, input_rate_hz: float, n: int, decimate: bool = True,
                   sweep: tuple[float, float] | None = None, domain: str = "if") -> "Receiver":
    """The receiver chain of a run, built by Hydra from ``receiver.chain``.

    ``receiver.chain`` is a partial ``_target_`` (by default :meth:`Receiver.build`) whose
    ``stages`` may replace any default stage by a module of the user's own, e.g.
    ``+receiver.chain.stages.detector._target_=mypkg.SquareLawDetector``; the fidelity level adds
    what only it knows (the input rate, the samples per pulse, the chirp direction).
    """
    from hydra.errors import HydraException
    from hydra.utils import instantiate

    from torchladar.config import ChainConfig, ConfigError, custom_stages

    rcv = cfg.receiver
    chain = getattr(rcv, "chain", None)
    # the default chain is built directly (instantiating it costs a millisecond per level)
    default = chain is None or (getattr(chain, "_target_", None) == ChainConfig._target_ and not custom_stages(cfg)
                                and getattr(chain, "_partial_", False) is True)
    try:
        make = Receiver.build if default else instantiate(chain)
        receiver = make(system=cfg.system, detector=rcv.detector, input_rate_hz=input_rate_hz, n=n,
                        decimate=decimate, sweep=sweep, domain=domain,
                        integration=getattr(rcv, "integration", "coherent"))
    except (ValueError, TypeError, ImportError, AttributeError, HydraException) as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"receiver.chain cannot be built (sim.fidelity = {cfg.sim.fidelity!r}, the chain after the "
                          f"photodiode on its {domain} signal): {type(err).__name__}: "
                          f"{str(err).strip().splitlines()[0] if str(err).strip() else ''}") from err
    if getattr(rcv, "adc_bits", None) is not None:  # off: nothing is added (the chain is bitwise unchanged)
        receiver.add_adc(rcv.adc_bits, rcv.adc_full_scale_a,
                         adc_rate_hz(cfg.system.pulse_length_s, cfg.system.lpf2_hz, rcv.adc_rate_hz))
    receiver.window = range_window(rcv)  # None for rect: the bins are untouched
    return receiver


def adc_samples(pulse_length_s: float, lpf2_hz: float, rate_hz: float | None = None) -> int:
    """The ADC's samples per pulse: ``2K + 2`` at the beat rate (``rate_hz`` None; K the range
    window's bins, ``floor(lpf2_hz*T)``), else ``round(rate_hz*T)`` (the rate is rounded to a
    whole number of samples per pulse)."""
    if rate_hz is None:
        return 2 * int(math.floor(lpf2_hz * pulse_length_s + 1e-9)) + 2
    return max(1, round(rate_hz * pulse_length_s))


def adc_rate_hz(pulse_length_s: float, lpf2_hz: float, rate_hz: float | None = None) -> float:
    """The ADC's sample rate [Hz]: :func:`adc_samples` over the pulse length T."""
    return adc_samples(pulse_length_s, lpf2_hz, rate_hz) / pulse_length_s


def run_stages(back: nn.ModuleDict, stages: Iterable[str], stage_taps: dict[str, str], range_spectrum: RangeSpectrum,
               sig: Signal, want: set, taps: dict) -> torch.Tensor:
    """Run the named ``stages`` of ``back`` on ``sig``, storing the wanted taps (samples; the
    ``presum_fft`` tap is the per-pulse range spectrum), and return the per-pulse range spectra.
    An untapped brick-wall LPF1 and the resampler after it run as one step
    (:meth:`BandFilter.then_resample`)."""
    stages = list(stages)
    skip = None
    for i, name in enumerate(stages):
        if name == skip:
            continue
        stage = back[name]
        nxt = back[stages[i + 1]] if i + 1 < len(stages) else None
        if name == "lpf1" and isinstance(stage, BandFilter) and isinstance(nxt, Resampler) \
                and stage_taps.get(name) not in want:
            fused = stage.then_resample(sig, nxt.sample_rate_hz)
            if fused is not None:
                sig, skip = fused, stages[i + 1]
                continue
        sig = stage(sig)
        tap = stage_taps.get(name)
        if tap in want:
            taps[tap] = sig.samples()
    per_pulse = range_spectrum(sig)
    if "presum_fft" in want:
        taps["presum_fft"] = per_pulse
    return per_pulse


#: the tap each stage's output is stored under (the thesis's signal names where it has them)
STAGE_TAPS = {"bpf1": "z_filt", "upconverter": "z3gig", "bpf2": "z3g_filt", "detector": "rect_z3gbp",
              "lpf1": "rect_z3gfilt", "iq_demodulator": "iq", "dechirp": "mult"}
DOMAINS = ("if", "baseband")


class Receiver(nn.Module):
    """The receive chain as named stage modules in the thesis's order.

    Parameters mirror ``torchladar/conf/system`` and ``torchladar/conf/receiver``; frequencies in Hz, times in s.
    ``dechirp_rate_hz=None`` keeps the input rate to the end (the literal chain).

    ``domain``: what the chain is fed. ``"if"``: the real photocurrent at the passband rate
    (the whole chain above). ``"baseband"``: the complex envelope, about f_IF, of the front end's
    output (for the envelope receiver, of BPF2's output about ``f_IF + f_up``): no front-end
    stages, the up-converter and BPF2 are folded into that envelope, the detector is the ideal
    envelope detector ``(2/pi)*|x/2| = |x|/pi`` (the full-wave rectifier's mean after LPF1), and
    the I/Q receiver starts at the dechirp.

    ``integration``: ``coherent`` (eq. 3-25, the mean of the pulses' complex spectra) or
    ``noncoherent`` (the root of the mean of ``|Y_p|**2``).

    ``reference_error``: the dechirp reference's frequency error (a reference-chirp correction,
    ``system.reference_correction``; :class:`~torchladar.waveform.ChirpNonlinearity`); None: linear.

    ``stages``: modules that replace the default stage of the same name (each maps a
    :class:`~torchladar.signal.Signal` to a Signal), e.g. ``{"detector": MySquareLaw()}``;
    the exact shortcuts that assume the default stage are then skipped for it.
    """

    def __init__(self, *, detector: str, receiver_bandwidth_hz: float, bpf1_hz: tuple[float, float],
                 upconversion_hz: float, bpf2_hz: tuple[float, float], lpf1_hz: float, lpf2_hz: float,
                 if_offset_hz: float, chirp_start_hz: float, chirp_rate_hz_s: float,
                 pulse_length_s: float, chirp_phase_rad: float = 0.0, filter_shape: str = "brickwall",
                 filter_order: int = 8, rf_amplifier_gain_db: float | None = None,
                 dechirp_rate_hz: float | None = None, domain: str = "if", integration: str = "coherent",
                 stages: Mapping[str, nn.Module] | None = None, reference_error: ChirpNonlinearity | None = None,
                 window_offset_s: float = 0.0):
        super().__init__()
        if detector not in ("envelope", "iq"):
            raise ValueError(f"detector = {detector!r} is invalid: use 'envelope' or 'iq'")
        if domain not in DOMAINS:
            raise ValueError(f"domain = {domain!r} is invalid: use one of {', '.join(DOMAINS)}")
        self.detector, self.domain = detector, domain
        self.dechirp_rate_hz = dechirp_rate_hz
        shape = dict(shape=filter_shape, order=filter_order)
        front: dict[str, nn.Module] = {}
        if domain == "if":
            front["photoreceiver"] = BandFilter(0.0, receiver_bandwidth_hz, **shape)
            if rf_amplifier_gain_db is not None:
                front["rf_amplifier"] = Gain(rf_amplifier_gain_db)
            front["bpf1"] = BandFilter(*bpf1_hz, **shape)
        chirp = dict(start_hz=chirp_start_hz, rate_hz_s=chirp_rate_hz_s, duration_s=pulse_length_s,
                     phase_rad=chirp_phase_rad, error=reference_error, offset_s=window_offset_s)
        back: dict[str, nn.Module] = {}
        if detector == "envelope":
            if domain == "if":
                back["upconverter"] = Mixer(upconversion_hz)
                back["bpf2"] = BandFilter(*bpf2_hz, **shape)
            # baseband: the up-conversion halves the amplitude and the rectifier's mean is 2/pi
            back["detector"] = LinearDetector() if domain == "if" else LinearDetector(scale=1 / math.pi)
            back["lpf1"] = BandFilter(0.0, lpf1_hz, **shape)
            if domain == "if":
                back["resample"] = Resampler(dechirp_rate_hz) if dechirp_rate_hz else nn.Identity()
            back["mean_removal"] = MeanRemoval()
            back["dechirp"] = Dechirp(**chirp, analytic=False)
        else:
            if domain == "if":
                back["iq_demodulator"] = IQDemodulator(if_offset_hz, dechirp_rate_hz or 0.0)
            back["dechirp"] = Dechirp(**chirp, analytic=True)
        back["lpf2"] = BandFilter(0.0, lpf2_hz, **shape)
        for name, stage in (stages or {}).items():
            where = front if name in front else back if name in back else None
            if where is None:
                from torchladar.config import one_of  # noqa: PLC0415 - as build_receiver imports config

                raise ValueError(f"stages: {name!r} is not a stage of this chain: "
                                 + one_of(name, [*front, *back], "its stages are"))
            where[name] = stage
        self.custom_stages = tuple(stages or ())
        self.front = nn.ModuleDict(front)
        self.back = nn.ModuleDict(back)
        self.stage_taps = {k: v for k, v in STAGE_TAPS.items() if k in front or k in back}
        self.range_spectrum = RangeSpectrum(lpf2_hz)
        self.integration = PulseIntegration(integration)
        #: the range window on each pulse's bins before the integration (``receiver.window``,
        #: :class:`~torchladar.windows.RangeWindow`; None: rect, none); the ``presum_fft`` tap is before it
        self.window: RangeWindow | None = None

    @classmethod
    def build(cls, *, system: Any, detector: str, input_rate_hz: float, n: int, decimate: bool = True,
              sweep: tuple[float, float] | None = None, domain: str = "if", integration: str = "coherent",
              stages: Mapping[str, nn.Module] | None = None) -> "Receiver":
        """The chain for ``system`` (``torchladar/conf/system``) fed ``n`` samples at ``input_rate_hz``.

        ``sweep``: the chirp's ``(start_hz, signed rate_hz_s)`` (default: the up chirp of
        ``system``); a down chirp (negative rate) mirrors the I/Q dechirp (:class:`Dechirp`).
        ``decimate``: dechirp at the lowest alias-free rate (:func:`dechirp_rate_hz`; exact).
        This is the ``_target_`` of ``receiver.chain`` (:func:`build_receiver`).
        """
        s = system
        start, rate = sweep or (s.chirp_start_hz, chirp_rate_hz_s(s))
        dechirp_rate = None
        if domain == "if":
            dechirp_rate = dechirp_rate_hz(input_rate_hz, n, dechirp_content_hz(s, detector), chirp_stop_hz(s)) \
                if decimate else None
            if detector == "iq" and dechirp_rate is None:
                dechirp_rate = input_rate_hz
        return cls(
            detector=detector, receiver_bandwidth_hz=s.receiver_bandwidth_hz,
            bpf1_hz=(s.bpf1_low_hz, s.bpf1_high_hz), upconversion_hz=s.upconversion_hz,
            bpf2_hz=(s.bpf2_low_hz, s.bpf2_high_hz), lpf1_hz=s.lpf1_hz, lpf2_hz=s.lpf2_hz,
            if_offset_hz=s.if_offset_hz, chirp_start_hz=start, chirp_rate_hz_s=rate, pulse_length_s=s.pulse_length_s,
            chirp_phase_rad=s.chirp_phase_rad, filter_shape=s.filter_shape, filter_order=s.filter_order,
            rf_amplifier_gain_db=s.rf_amplifier_gain_db if s.rf_amplifier else None,
            dechirp_rate_hz=dechirp_rate, domain=domain, integration=integration, stages=stages,
            reference_error=reference_nonlinearity(s), window_offset_s=window_start_s(s),
        )

    @classmethod
    def from_config(cls, system: Any, receiver: Any, input_rate_hz: float, n: int,
                    decimate: bool = True, sweep: tuple[float, float] | None = None) -> "Receiver":
        """The default chain for the ``system`` and ``receiver`` config groups (no custom stages)."""
        return cls.build(system=system, detector=receiver.detector, input_rate_hz=input_rate_hz, n=n,
                         decimate=decimate, sweep=sweep, integration=getattr(receiver, "integration", "coherent"))

    def add_adc(self, bits: int, full_scale_a: float, sample_rate_hz: float) -> None:
        """Append an :class:`~torchladar.stages.ADC` after LPF2 (the last back-end stage), before the
        range spectrum: where a stretch-processing receiver digitises."""
        self.back["adc"] = ADC(bits, full_scale_a, sample_rate_hz)

    @property
    def adc(self) -> ADC | None:
        return self.back["adc"] if "adc" in self.back else None

    @property
    def tap_names(self) -> tuple[str, ...]:
        return ENVELOPE_TAPS if self.detector == "envelope" else IQ_TAPS

    def check_taps(self, taps: Iterable[str]) -> None:
        for t in taps:
            if t not in TAP_NAMES:
                raise ValueError(f"unknown tap {t!r}: use one of {', '.join(TAP_NAMES)}")

    def front_end(self, z: Signal, stop_before: str | None = None) -> Signal:
        """Photoreceiver -> [RF amplifier] -> BPF1 (linear); ``stop_before="bpf1"`` gives z."""
        for name, stage in self.front.items():
            if name == stop_before:
                break
            z = stage(z)
        return z

    def back_end(self, z_filt: Signal, want: Iterable[str] = (), taps: dict | None = None) -> torch.Tensor:
        """Everything after BPF1; returns the integrated range spectrum ``(..., K)``.

        ``want``: tap names to store (as samples, except ``presum_fft``) into ``taps``.
        """
        want = set(want)
        if "z_filt" in want:
            taps["z_filt"] = z_filt.samples()
        return self._finish(z_filt, list(self.back), want, taps)

    def back_end_band(self, band: torch.Tensor, band_start: int, n: int, sample_rate_hz: float,
                      want: Iterable[str] = (), taps: dict | None = None) -> torch.Tensor:
        """:meth:`back_end` for a BPF1 output given as its rfft bins ``band`` on ``[band_start,
        band_start + width)`` (zero elsewhere: the band the front end passes).

        The first back-end stage reads only that band: the envelope chain's up-converter
        computes just the bins its brick-wall BPF2 keeps (:meth:`Mixer.band`), the I/Q
        demodulator just its output bins (:meth:`IQDemodulator.band`), so no full-rate spectrum is
        built, cloned or filled before the detector. The same numbers as :meth:`back_end` on the
        zero-padded spectrum (which it falls back to when a tap before the detector is wanted, a
        filter is not a brick wall, or a frequency is not a whole bin).
        """
        want = set(want)
        names = list(self.back)
        sig = None
        default = lambda name, kind: isinstance(self.back[name], kind)  # noqa: E731 - not a custom stage
        if self.detector == "envelope" and not want & {"z_filt", "z3gig", "z3g_filt"} and default("bpf2", BandFilter) \
                and default("upconverter", Mixer):
            bpf2 = self.back["bpf2"].filter
            if bpf2.shape == "brickwall":
                lo, hi = bpf2.bin_range(n, sample_rate_hz)
                y = self.back["upconverter"].band(band, band_start, n, sample_rate_hz, lo, hi)
                if y is not None:
                    out = band.new_zeros(band.shape[:-1] + (n // 2 + 1,))
                    out[..., lo:hi] = y
                    sig, first = Signal.from_spectrum(out, n, sample_rate_hz, False), names.index("detector")
        elif self.detector == "iq" and not want & {"z_filt"} and default("iq_demodulator", IQDemodulator):
            sig, first = self.back["iq_demodulator"].band(band, band_start, n, sample_rate_hz), 0
            if sig is not None:
                if "iq" in want:
                    taps["iq"] = sig.samples()
                first = 1
        if sig is None:  # the general route: the zero-padded spectrum through every stage
            full = band.new_zeros(band.shape[:-1] + (n // 2 + 1,))
            full[..., band_start:band_start + band.shape[-1]] = band
            return self.back_end(Signal.from_spectrum(full, n, sample_rate_hz, False), want, taps)
        return self._finish(sig, names[first:], want, taps)

    def spectra_after(self, stage: str, sig: Signal) -> torch.Tensor:
        """The per-pulse range spectra ``(..., pulses, K)`` of ``sig`` fed to the stages after
        ``stage`` (no integration): for a signal known at a stage's output, e.g. the rectifier's
        expected output (:class:`~torchladar.levels.rician.RicianLevel`)."""
        names = list(self.back)
        return run_stages(self.back, names[names.index(stage) + 1:], self.stage_taps, self.range_spectrum, sig, set(), {})

    def _finish(self, sig: Signal, stages: list[str], want: set, taps: dict) -> torch.Tensor:
        """The back-end stages ``stages`` (in order), the range spectrum, the range window and the integration."""
        per_pulse = run_stages(self.back, stages, self.stage_taps, self.range_spectrum, sig, want, taps)
        return self.integration(per_pulse if self.window is None else self.window(per_pulse))

    def stage_rows(self, pulses: int, n: int, sample_rate_hz: float, dtype: str) -> tuple[list[dict], float]:
        """Plan rows (:meth:`Level.plan <torchladar.levels.base.Level.plan>`) of the back-end
        stages for ``n`` input samples at ``sample_rate_hz``, and the rate they end at."""
        rate, m, cplx = sample_rate_hz, n, False
        out_rate = self.dechirp_rate_hz or sample_rate_hz
        rows = []
        for name, stage in self.back.items():
            if name in ("resample", "iq_demodulator"):
                rate, m = out_rate, round(n * out_rate / sample_rate_hz)
                cplx = cplx or name == "iq_demodulator"
            if name == "adc":
                m, rate = round(m * stage.sample_rate_hz / rate), stage.sample_rate_hz
            if isinstance(stage, nn.Identity):
                continue
            domain = "samples" if name in ("detector", "dechirp", "adc") else "spectrum"
            rows.append(dict(stage=name, domain=domain, rate_hz=rate, shape=[pulses, m], dtype=dtype,
                             note=self._note(name, stage, cplx)))
        return rows, rate

    def _note(self, name: str, stage: nn.Module, cplx: bool) -> str:
        if name in self.custom_stages:
            return f"custom stage {type(stage).__module__}.{type(stage).__qualname__}"
        if name == "adc":
            return (f"{stage.bits}-bit ADC, FS {stage.full_scale:.4g} A, q {stage.step:.4g} A"
                    + ("; I and Q each" if self.detector == "iq" else "; real"))
        if self.domain == "if":
            return "complex" if cplx else "real"
        return {"detector": "ideal envelope (2/pi)|x|/2",
                "dechirp": "real" if self.detector == "envelope" else "complex"}.get(name, "")

    def range_bins(self, n: int, sample_rate_hz: float) -> range:
        """The DFT bins of the range window at the dechirp's rate (given the input n and rate)."""
        rate = self.dechirp_rate_hz or sample_rate_hz
        return self.range_spectrum.bins(round(n * rate / sample_rate_hz), rate)

    def output_bin_hz(self, n: int, sample_rate_hz: float) -> float:
        return sample_rate_hz / n  # resampling keeps the bin width 1/T

    def forward(self, z: torch.Tensor, sample_rate_hz: float, want: Iterable[str] = (),
                taps: dict | None = None) -> torch.Tensor:
        """The full chain on a photocurrent ``z`` ``(trials, pulses, n)`` [A] at ``sample_rate_hz``."""
        taps = {} if taps is None else taps
        return self.back_end(self.front_end(Signal.from_samples(z, sample_rate_hz)), want, taps)
