"""Typed configuration: the dataclasses behind ``torchladar/conf/`` (checked by :mod:`torchladar.validation`).

The dataclasses are registered in Hydra's ConfigStore, so a misspelt key or a wrong type in a
YAML file or an override is an error before anything runs. :func:`validate` then checks
values and cross-checks (bands against the sample rate, the target against the gate's beat
window, ...) and raises :class:`ConfigError` naming the key, the value and what is allowed.

Groups (``torchladar/conf/<group>/<option>.yaml``):

``system``   the transceiver hardware: laser, chirp, LO, photodiode, RF filters
``scene``    the target: range, range gate, reflectivity, received power
``receiver`` the detector (``envelope`` as the thesis, ``iq`` linear) and the range read-out
``sim``      how to compute it: fidelity, trials, pulses, dtype, device, seed, taps
``budget``   link-budget conventions: ``physical`` (default) or ``thesis`` (its numbers)
``impairments`` target models, laser phase noise, Doppler (``none``: all off; docs/physics.md)
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import typing
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf



@dataclass
class SystemConfig:
    """Transceiver hardware (thesis sections 3.3, 4.2 and 5.3). SI units."""

    name: str = MISSING
    # laser and transmitter (eq. 3-2)
    wavelength_m: float = 1319e-9  # laser wavelength [m]
    transmit_power_w: float = 10e-3  # laser power before the optical amplifier [W]
    optical_amplifier_gain_db: float = 23.0  # optical amplifier gain (eq. 3-2) [dB]
    aperture_diameter_m: float = 1.0  # transmit/receive aperture D [m] (eqs. 3-4, 3-2)
    system_efficiency: float = 0.3  # optical efficiency of the transceiver (eq. 3-2)
    # chirp waveform (eq. 4-1) and modulation (eq. 4-2)
    chirp_start_hz: float = 100e6  # RF chirp start frequency f0 (eq. 4-1) [Hz]
    chirp_bandwidth_hz: float = 260e6  # chirp bandwidth B [Hz]
    pulse_length_s: float = 40e-6  # chirp (pulse) length T [s]
    pri_s: float = 100e-6  # pulse repetition interval [s]
    chirp_phase_rad: float = 0.0  # chirp start phase phi [rad]
    chirp_direction: str = "up"  # up | down (from the stop frequency) | up_down (alternate pulses: up, down, ...)
    # FMCW (docs/physics.md, section 10): the sweeps back to back at 100 % duty (system.pri_s = system.pulse_length_s)
    waveform: str = "chirped_am"  # chirped_am (the thesis's chirp pulses, every system.pri_s) | fmcw (a continuous sweep, system.pri_s = system.pulse_length_s)
    # a pulse longer than the processed window (docs/physics.md, section 11): the receiver processes T_w of the pulse
    processing_window_s: Optional[float] = None  # the processed window T_w [s] after the gate (null: the pulse, T_w = T); below system.pulse_length_s: a longer pulse
    sweep: str = "sawtooth"  # fmcw: sawtooth (every sweep in system.chirp_direction, up or down) | triangle (up, down, ...: system.chirp_direction = up_down)
    # chirp nonlinearity (docs/physics.md, section 6): the transmitted chirp's instantaneous-frequency error df(t)
    chirp_nonlinearity_model: str = "none"  # none (a linear chirp) | polynomial (A*P_n(2t/T - 1), Legendre) | sinusoidal (A*sin(2*pi*t/P))
    chirp_nonlinearity_hz: float = 1e6  # its peak frequency error A [Hz] (0: none)
    chirp_nonlinearity_order: int = 2  # polynomial: the order n, 2 (quadratic bow) | 3 (cubic)
    chirp_nonlinearity_period_s: float = 10e-6  # sinusoidal: the ripple period P [s]
    reference_correction: bool = False  # the receiver's reference chirp carries the same error (a reference-chirp correction)
    modulation_index: float = 1.0  # AM modulation index a (eq. 4-2)
    modulation: str = "field"  # field | intensity
    # local oscillator and photodiode (eqs. 3-12, 3-13, 3-16)
    lo_power_w: float = 1e-3  # LO power P_LO [W]
    if_offset_hz: float = 600e6  # LO frequency shift f_IF (the AOM) [Hz]; 0: homodyne, a 90-degree optical hybrid (receiver.detector=iq)
    # homodyne (f_IF = 0): the band-pass on |f| of I and Q that replaces BPF1 (docs/physics.md, section 8)
    homodyne_filter_low_hz: float = 50e6  # homodyne: the lower edge of I and Q's band-pass on |f| (it replaces BPF1), a DC block below the chirp's start [Hz]
    homodyne_filter_high_hz: float = 400e6  # homodyne: its upper edge, a low-pass above the chirp's stop [Hz]
    # the LO laser's relative intensity noise, one-sided, white over the IF band [dB/Hz]; null: none
    lo_rin_db_hz: Optional[float] = None
    polarization_angle_rad: float = 0.0  # angle gamma between the return's and the LO's polarisation states on the Poincare sphere (twice the angle between two linear polarisations; eq. 3-17's cos(gamma/2)) [rad]
    # a multimode (large-core) receiver (docs/physics.md, section 9): the spatial modes of the return it collects
    receiver_modes: int = 1  # M, an integer 1..64 (1: single-mode fibre, the thesis's receiver)
    mode_combining: str = "single_lo"  # single_lo (one LO mode: the heterodyne signal is one mode's) | incoherent (each mode against its own LO, powers summed)
    responsivity_a_w: float = 0.7  # photodiode responsivity [A/W]
    nep_w_rthz: float = 2.4e-11  # photoreceiver noise-equivalent power (eq. 3-12) [W/sqrt(Hz)]
    dark_current_a: float = 1e-9  # photodiode dark current [A]
    receiver_bandwidth_hz: float = 800e6  # photoreceiver bandwidth B_rec [Hz]
    # optional RF amplifier after the photoreceiver (thesis 4.2-2-2 a)
    rf_amplifier: bool = False
    rf_amplifier_gain_db: float = 30.0  # its power gain [dB]
    rf_amplifier_noise_figure_db: float = 5.5  # its noise figure F [dB]
    load_resistance_ohm: float = 50.0  # the load the amplifier's noise is referred through [ohm]
    # RF chain (thesis 5.3): BPF1 -> x cos(2 pi f_up t) -> BPF2 -> |.| -> LPF1 -> dechirp -> LPF2
    bpf1_low_hz: float = 160e6  # BPF1 lower edge [Hz]
    bpf1_high_hz: float = 1.06e9  # BPF1 upper edge [Hz]
    upconversion_hz: float = 3e9  # up-converter frequency f_up [Hz]
    bpf2_low_hz: float = 3.2e9  # BPF2 lower edge [Hz]
    bpf2_high_hz: float = 4.0e9  # BPF2 upper edge [Hz]
    lpf1_hz: float = 467e6  # LPF1 cut-off, after the rectifier [Hz]
    lpf2_hz: float = 10.7e6  # LPF2 cut-off, after the dechirp: the range window [Hz]
    filter_shape: str = "brickwall"  # brickwall | butterworth
    filter_order: int = 8  # Butterworth order


@dataclass
class TargetConfig:
    """One point target of ``scene.targets``: its range, power, phase, and its own motion and target
    model (docs/physics.md, sections 1 and 3). Its Doppler is ``f_D,k = -2*(v_k - v_platform)/lambda``
    with ``v_k`` = ``velocity_m_s`` and the platform's ``impairments.platform_velocity_m_s`` (common to
    every target); its target factor ``g_k`` is drawn from random streams of its own, with the
    ``impairments`` group's Rician K and speckle correlation."""

    range_m: float = MISSING  # its range R [m]
    input_power_dbm: Optional[float] = None  # its received power [dBm]; null: the link budget's at its range and reflectivity
    reflectivity: float = 0.5  # Lambertian reflectivity (eq. 3-6), for the link budget's power
    phase_rad: float = 0.0  # optical phase of its return relative to the LO (sets how returns in one cell interfere)
    velocity_m_s: float = 0.0  # its line-of-sight velocity [m/s], positive away from the transceiver (its own Doppler)
    model: str = "none"  # its target model: none | glint | speckle | mixture (K and rho from impairments)


@dataclass
class SceneConfig:
    """The targets seen through a range gate: one extended Lambertian target (``range_m``,
    ``input_power_dbm``, ``reflectivity``, ``phase_rad``), or the point targets of ``targets``."""

    name: str = MISSING
    range_m: float = 600e3  # target range R [m]
    gate_m: float = 599.9e3  # range gate: the dechirp reference starts at 2*gate/c [m]
    reflectivity: float = 0.5  # Lambertian target reflectivity (eq. 3-6)
    extinction_per_m: float = 0.0  # atmospheric extinction alpha, two-way exp(-2*alpha*R) [1/m]
    input_power_dbm: Optional[float] = None  # null: the link budget's received power
    phase_rad: float = 0.0  # optical phase of the return relative to the LO
    fried_parameter_m: Optional[float] = None  # turbulence coherence length r0 at the receiver; null: none
    # several point targets, each {range_m, input_power_dbm, reflectivity, phase_rad, velocity_m_s, model}: they
    # replace the one target above (range_m, input_power_dbm, reflectivity and phase_rad are then not used); their
    # fields add, each with its own Doppler and target factor (docs/physics.md, sections 1 and 3).
    # The scalar figures of merit (output SNR, range error) are the first target's; the CFAR scores each
    targets: List[TargetConfig] = field(default_factory=list)


@dataclass
class ChainConfig:
    """The receiver chain, built by ``hydra.utils.instantiate`` (:func:`torchladar.receiver.build_receiver`):
    a partial ``_target_`` that the fidelity level completes with the input rate and length.
    ``stages`` replaces default stages by name with the user's own modules (``_target_`` nodes)."""

    _target_: str = "torchladar.receiver.Receiver.build"
    _partial_: bool = True
    stages: Dict[str, Any] = field(default_factory=dict)


@dataclass
class CfarConfig:
    """Detection without the truth: CFAR on the integrated range spectrum (torchladar.cfar)."""

    method: str = "none"  # none | ca (cell averaging) | os (ordered statistic)
    pfa: float = 1.0e-4  # design per-cell false-alarm probability
    train: int = 16  # training cells on each side of the cell under test
    guard: int = 2  # guard cells on each side, left out of the training
    # os: the rank of the noise estimate among the 2*train cells (doppler: the map's M training cells); null: 3/4 of them
    rank: Optional[int] = None
    match_bins: float = 1.0  # scoring: a detection within this many bins of the true beat is the target's
    # search a spectrum interpolated this many times finer than the bins (zero padding; 2 tells apart
    # targets in adjacent bins; ranges then by the zoom refinement); 1: the DFT's bins
    oversample: int = 1
    # detect on the range-Doppler map (torchladar.range_doppler: 2-D CFAR of `method`, the I/Q receiver and
    # at least max(2, 2*(doppler_train + doppler_guard) + 1) pulses, 11 by default; the detections get
    # doppler_hz and velocity_m_s); false: the integrated range spectrum
    doppler: bool = False
    doppler_train: int = 4  # doppler: training cells each side of the cell under test along Doppler
    doppler_guard: int = 1  # doppler: guard cells each side along Doppler


@dataclass
class ReceiverConfig:
    """What follows the RF chain: the detector and the range read-out."""

    name: str = MISSING
    detector: str = "envelope"  # envelope (thesis) | iq (linear I/Q)
    balanced: bool = False  # a balanced pair of photodiodes (docs/physics.md, section 5); false: one photodiode
    cmrr_db: float = 25.0  # the balanced pair's common-mode rejection [dB] (only used when balanced)
    chain: ChainConfig = field(default_factory=ChainConfig)
    # a name of torchladar.estimation.ESTIMATORS, or a {_target_: ...} node of the user's own
    estimator: Any = "candan"
    detection_pfa: float = 1e-4  # per-cell false-alarm probability of the simple threshold at a known noise level (-ln(Pfa); against the floor estimated from the far bins rect realises 1.11 Pfa at 1e-4 in the 40 us window: docs/conventions.md)
    integration: str = "coherent"  # coherent (mean of Y, eq. 3-25) | noncoherent (mean of |Y|^2)
    cfar: CfarConfig = field(default_factory=CfarConfig)  # detections without the truth (detections.parquet)
    # an ADC on the dechirped beat after LPF2, before the range FFT (docs/physics.md, section 7)
    adc_bits: Optional[int] = None  # null: ideal (no ADC) | its resolution b, an integer 1..24
    adc_full_scale_a: float = 1e-6  # full scale FS [A, the dechirped signal's units]: codes -2^(b-1)..2^(b-1)-1 of q = 2*FS/2^b
    adc_rate_hz: Optional[float] = None  # null: the beat rate (2K+2)/T; else >= (2K+1)/T (just above 2*system.lpf2_hz)
    # a range window on the dechirped pulse (torchladar/windows.py; docs/conventions.md, "Range windows")
    window: str = "rect"  # rect (none) | hann | hamming | blackman_harris | taylor
    taylor_nbar: int = 4  # taylor: the nearly equal sidelobes nbar (an integer >= 2)
    taylor_sll_db: float = 30.0  # taylor: their level below the peak [dB]


@dataclass
class SimConfig:
    """How the scene is computed."""

    name: str = MISSING
    fidelity: str = "passband"  # passband | if | baseband | beat | rician | budget | auto
    # rician: null: the noise profile in closed form (signal x noise products included); P: measured
    # instead by a pilot of P pulses of the baseband chain, a check (below photodiode CNR -10 dB
    # pulse pairs, the same noise without the signal as a control variate)
    pilot_pulses: Optional[int] = None
    # beat, budget, rician: the range window's mean from the exact chain (the if level, noise-free,
    # once per scene); null: for a strong return only (torchladar/levels/exact_mean.py)
    exact_mean: Optional[bool] = None
    tolerance_db: float = 0.5  # auto: the largest output-SNR error allowed against passband
    baseband_sample_rate_hz: float = 1.25e9  # complex-envelope rate of the baseband level
    trials: int = 8  # independent noise realisations (Monte Carlo trials)
    pulses: int = 10  # pulses per trial, integrated (eq. 3-25)
    seed: int = 0  # random seed (each trial its own stream, torchladar/rng.py)
    dtype: str = "float32"  # float32 | float64
    device: str = "auto"  # cpu | cuda | auto
    max_memory_gb: float = 2.0  # one chunk's working set plus the arrays held for the run (torchladar.resources)
    max_runtime_s: Optional[float] = None  # refuse a run estimated longer than this [s]; null: no limit
    # keep every trial's spectrum and range estimate in memory (Outcome.spectrum); false: stream
    # the trials (read out chunk by chunk, rows to per_trial.parquet); null: keep when they take
    # at most half of max_memory_gb (torchladar.resources)
    keep_spectra: Optional[bool] = None
    per_trial_file: bool = True  # the app writes per_trial.parquet (one row per trial and chirp)
    # what the run returns to a Hydra sweeper (Optuna, ...): a results key or a list of them,
    # e.g. output_snr_db, simulation.detection_probability, config.system.lo_power_w (torchladar.objective)
    objective: Any = None
    objective_target: Optional[float] = None  # return |objective - target| (a single objective)
    passband_carrier_hz: float = 2e9  # stand-in for the optical carrier (thesis 5.3)
    passband_sample_rate_hz: float = 10e9  # passband sample rate [Hz]
    decimate_dechirp: bool = True  # dechirp at the lowest alias-free rate (exact); false: literal chain
    thermal_noise: bool = True  # draw the thermal noise (eq. 3-12)
    shot_noise: bool = True  # draw the shot noise (eq. 3-13)
    taps: list[str] = field(default_factory=list)  # intermediate signals to keep (docs/conventions.md)
    plots: bool = True  # write range_spectrum.png and taps.png
    resume: bool = True  # skip a job whose run dir holds complete results for the same config
    allow_env: bool = False  # allow ${oc.env:...} in values (their resolved text goes into results.json)


@dataclass
class BudgetConfig:
    """Conventions of the link budget (see ``torchladar.budget`` and docs/reproduction.md)."""

    name: str = MISSING
    aperture_constant: float = 1.0  # K_a of eq. 3-4
    near_field: bool = True  # beamwidth of eq. 3-4 in the near field
    solid_angle: str = "cone"  # cone (physical) | theta_squared (eq. 3-3 as written)
    coherent_factor: float = 2.0  # 2: mean square of eq. 3-16; 1: eq. 3-19
    incoherent_shot_current_a: Optional[float] = None  # null: resp*P_r + I_dark
    coherent_shot_current_a: Optional[float] = None  # null: resp*(P_lo + P_r) + I_dark
    electron_charge_c: Optional[float] = None  # null: CODATA


@dataclass
class ImpairmentConfig:
    """Impairments of the return (``torchladar.impairments``, docs/physics.md); ``none``: all off,
    and off is bitwise the unimpaired run. Turbulence is ``scene.fried_parameter_m``."""

    name: str = "none"
    # target model (eqs. 2-2 to 2-4): a complex factor g[trial, pulse] on the return field
    target: str = "none"  # none (deterministic) | glint | speckle | mixture (Rician)
    rician_k: float = 1.0  # mixture: glint power over speckle power
    speckle_correlation: float = 0.0  # AR(1) coefficient rho of the speckle across pulses (0..1)
    # laser phase noise: a Wiener phase of full linewidth dnu (0: off; a typical fibre laser: 5 kHz)
    laser_linewidth_hz: float = 0.0
    phase_noise_grid: int = 4096  # points per pulse the phase is drawn on (then interpolated)
    # Doppler (eq. 2-5), line-of-sight components: target positive receding, platform positive
    # toward the target; f_D = -2*(v_target - v_platform)/lambda
    target_velocity_m_s: float = 0.0
    platform_velocity_m_s: float = 0.0  # the platform's line-of-sight velocity [m/s]


@dataclass
class BatchGrid:
    """Values of the parameters that ``experiment=batch_sweep`` sweeps as per-trial tensors."""

    input_power_dbm: list[float] = field(default_factory=list)  # input powers [dBm]
    lo_power_w: list[float] = field(default_factory=list)  # LO powers [W]
    nep_w_rthz: list[float] = field(default_factory=list)  # NEPs [W/sqrt(Hz)]
    modulation_index: list[float] = field(default_factory=list)  # modulation indices


@dataclass
class ExperimentConfig:
    """A thesis experiment run inside one job (``torchladar/conf/experiment/<name>.yaml``; ``none``: the
    plain scene). Each experiment reads the lists it needs; see ``torchladar/experiments``."""

    name: str = "none"
    receivers: list[str] = field(default_factory=lambda: ["envelope", "iq"])  # the detectors compared
    input_powers_dbm: list[float] = field(default_factory=list)  # input powers [dBm] (integration)
    lo_powers_w: list[float] = field(default_factory=list)  # LO powers [W] (mdp_lo, lo_snr, lo_rin)
    pulses_list: list[int] = field(default_factory=list)  # pulse counts (integration)
    modulation_indices: list[float] = field(default_factory=list)  # modulation indices (mdp_modulation)
    neps_w_rthz: list[float] = field(default_factory=list)  # NEPs [W/sqrt(Hz)] (mdp_nep)
    snrs_db: list[float] = field(default_factory=list)  # output SNRs [dB] (range_accuracy, impairment_speckle)
    estimators: list[str] = field(default_factory=list)  # range estimators compared (range_accuracy)
    search_dbm: list[float] = field(default_factory=lambda: [-110.0, -40.0])  # MDP search interval
    pd_target: float = 0.9  # the detection probability that defines the MDP
    trials_per_point: int = 64  # Monte Carlo trials per point
    thesis_units: bool = False  # reproduce the thesis's unit slips (tables 5-1 to 5-4)
    # batch_sweep: the grid (cartesian product of the non-empty lists) swept inside ONE batch
    batch: BatchGrid = field(default_factory=lambda: BatchGrid())
    # impairments: which sweep (speckle | phase_noise | doppler | turbulence) and its values
    impairment: str = "speckle"
    ranges_m: list[float] = field(default_factory=list)  # ranges [m] (impairment_phase_noise)
    linewidths_hz: list[float] = field(default_factory=list)  # laser linewidths [Hz] (impairment_phase_noise)
    velocities_m_s: list[float] = field(default_factory=list)  # line-of-sight velocities [m/s] (impairment_doppler)
    d_over_r0: list[float] = field(default_factory=list)  # aperture over Fried parameter (impairment_turbulence)
    targets: list[str] = field(default_factory=list)  # roc: target models (none: steady, speckle)
    pfas: list[float] = field(default_factory=list)  # roc: design false-alarm probabilities
    windows_s: list[float] = field(default_factory=list)  # excess_pulse: processed windows T_w [s] (system.pulse_length_s: the whole pulse)
    adc_bits: list[int] = field(default_factory=list)  # adc: the resolutions swept at FS = adc_loading*rms
    adc_loadings: list[float] = field(default_factory=list)  # adc: full scales swept, over the rms at the ADC (at receiver.adc_bits)
    # scan: a pixels x pixels raster over a 3-D scene (torchladar/terrain.py), each pixel a trial
    scan_pixels: int = 64
    footprint_samples: int = 16  # scan: points sampled across each beam footprint
    height_map: Optional[str] = None  # scan: a .npy array of surface heights [m]; null: the built-in scene
    extent_m: Optional[float] = None  # scan: the scene's side [m]; null: pixels x the footprint's 1/e^2 diameter
    adc_loading: float = 5.0  # adc: the full scale of the bits sweep, over the rms at the ADC
    receiver_modes: list[int] = field(default_factory=list)  # multimode: the mode counts M compared (incoherent)


@dataclass
class Config:
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    system: SystemConfig = MISSING
    scene: SceneConfig = MISSING
    receiver: ReceiverConfig = MISSING
    sim: SimConfig = MISSING
    budget: BudgetConfig = MISSING
    impairments: ImpairmentConfig = field(default_factory=ImpairmentConfig)


#: the longest job directory name a sweep writes [bytes] (file systems allow 255)
MAX_DIRNAME_BYTES = 200


def targets_override(*targets: dict) -> str:
    """The ``scene.targets`` override (Hydra's override grammar) of point targets given as dicts of
    :class:`TargetConfig` keys: numbers exactly (their ``repr``), strings as they are.

    >>> targets_override(dict(range_m=100.0, input_power_dbm=-70), dict(range_m=100.5, model="speckle"))
    'scene.targets=[{range_m:100.0,input_power_dbm:-70},{range_m:100.5,model:speckle}]'
    """
    value = lambda v: v if isinstance(v, str) else repr(v)  # noqa: E731
    return "scene.targets=[" + ",".join("{" + ",".join(f"{k}:{value(v)}" for k, v in t.items()) + "}"
                                        for t in targets) + "]"


def safe_dirname(name: Any) -> str:
    """A job directory name made from Hydra's ``override_dirname`` as one harmless path component:
    path separators become ``_``, a run of dots ``..`` becomes ``__`` (so no value such as
    ``scene.name=../../x`` can leave the sweep directory), control characters become ``_``, and a name
    over :data:`MAX_DIRNAME_BYTES` bytes is cut and ends with a hash of the whole name (kept unique).
    The ``torchladar.dirname`` resolver of ``hydra.sweep.subdir`` (``torchladar/conf/config.yaml``).

    >>> safe_dirname("scene.name=../../../escaped")
    'scene.name=_________escaped'
    """
    import hashlib
    import re

    text = str(name)
    out = re.sub(r"\.\.+", lambda m: "_" * len(m.group()), re.sub(r"[/\\\x00-\x1f]", "_", text))
    if len(out.encode()) > MAX_DIRNAME_BYTES:
        digest = hashlib.sha256(text.encode()).hexdigest()[:12]
        out = out.encode()[:MAX_DIRNAME_BYTES - 13].decode(errors="ignore") + "~" + digest
    return out


def register_configs() -> None:
    """Register the schemas (``torchladar/conf/config.yaml`` and each group option extend them) and
    the ``torchladar.dirname`` resolver (:func:`safe_dirname`)."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("torchladar.dirname"):
        OmegaConf.register_new_resolver("torchladar.dirname", safe_dirname)
    cs = ConfigStore.instance()
    cs.store(name="torchladar_schema", node=Config)
    for group, node in [
        ("system", SystemConfig),
        ("scene", SceneConfig),
        ("receiver", ReceiverConfig),
        ("sim", SimConfig),
        ("budget", BudgetConfig),
        ("experiment", ExperimentConfig),
        ("impairments", ImpairmentConfig),
    ]:
        cs.store(group=group, name="schema", node=node)


class ConfigError(ValueError):
    """A configuration value is out of range or inconsistent; the message names the key."""


def one_of(value: Any, options: Any, lead: str = "must be one of", tail: str = "") -> str:
    """``must be one of a, b, c`` (then ``tail``), with the nearest option to a misspelt ``value``."""
    options = [str(o) for o in options]
    hint = difflib.get_close_matches(value, options, n=1) if isinstance(value, str) else []
    return f"{lead} {', '.join(options)}{tail}" + (f"; did you mean {hint[0]!r}?" if hint else "")


def doppler_cfar(cfg: Any) -> bool:
    """Whether the run detects on the range-Doppler map (``receiver.cfar.doppler`` with a CFAR on)."""
    c = getattr(getattr(cfg, "receiver", None), "cfar", None)
    return c is not None and c.method != "none" and bool(getattr(c, "doppler", False))


def custom_stages(cfg: Any) -> list[str]:
    """The names of the receiver stages the configuration replaces (``receiver.chain.stages``)."""
    chain = getattr(cfg.receiver, "chain", None)
    stages = chain.get("stages") if hasattr(chain, "get") else getattr(chain, "stages", None)
    return sorted(stages or {})


def read_once(cfg: Any, resolved: dict | None = None) -> Any:
    """A composed configuration as the plain dataclasses of its schema (:class:`Config`), its
    interpolations resolved, for the code that reads it throughout a run: a DictConfig lookup
    costs tens of microseconds, a dataclass attribute tens of nanoseconds, and a run's setup reads
    several hundred keys. Anything else (an untyped DictConfig, an already typed config, a
    namespace of tensors from :mod:`torchladar.differentiable`) is returned as it is.

    ``resolved``: the DictConfig's resolved content, when the caller has it (what
    :func:`~torchladar.validation.validate` returns): the dataclasses are built from it
    (:func:`from_content`), the same values as ``OmegaConf.to_object`` in a tenth of its time."""
    if OmegaConf.is_config(cfg) and OmegaConf.get_type(cfg) is Config:
        return OmegaConf.to_object(cfg) if resolved is None else from_content(Config, resolved)
    return cfg


def from_content(schema: type, content: dict) -> Any:
    """The dataclass ``schema`` from a structured config's resolved content (plain dicts and lists,
    already converted to the schema's types by OmegaConf): each nested dataclass, and each element
    of a list of them, built in turn; every other value as it is (``Any`` and ``Dict`` fields stay
    plain dicts, as ``OmegaConf.to_object`` leaves them)."""
    hints = _schema_hints(schema)
    values = {}
    for name, value in content.items():
        kind = hints[name]
        if value is not None and dataclasses.is_dataclass(kind):
            value = from_content(kind, value)
        elif value is not None and typing.get_origin(kind) in (list, List) and dataclasses.is_dataclass(
                (typing.get_args(kind) or (None,))[0]):
            value = [from_content(typing.get_args(kind)[0], v) for v in value]
        else:
            value = _plain(value)
        values[name] = value
    return schema(**values)


def _plain(value: Any) -> Any:
    """A resolved value with its dicts and lists as plain ones, all the way down."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return [_plain(v) for v in value] if isinstance(value, list) else value


@functools.cache
def _schema_hints(schema: type) -> dict[str, Any]:
    """A schema dataclass's field types, ``Optional[X]`` as ``X``."""
    hints = {}
    for name, kind in typing.get_type_hints(schema).items():
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        optional = typing.get_origin(kind) is typing.Union and len(args) == 1
        hints[name] = args[0] if optional else kind
    return hints

