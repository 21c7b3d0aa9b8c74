"""Bad inputs stop at validation with a configuration error naming the key, before anything runs.

Generated from the schema: every numeric key of every group (and every numeric list element)
given nan, +-inf or +-1e308; every integer key given a non-integer on the command line; every
boolean given a non-boolean. Plus the hand-found cases of the adversarial review."""

from __future__ import annotations

import copy
import math
from dataclasses import fields
from typing import get_type_hints

import pytest
from omegaconf import OmegaConf

from torchladar.compose import compose
from torchladar.config import BatchGrid, Config, ConfigError
from torchladar.validation import _numeric_fields, check_overrides, validate

BASE = compose(["sim.plots=false"])
GROUPS = [(g, schema) for g, schema in get_type_hints(Config).items()] + [("experiment.batch", BatchGrid)]
NUMERIC = [(f"{g}.{name}", kind, str({f.name: f for f in fields(schema)}[name].type))
           for g, schema in GROUPS for name, kind in _numeric_fields(schema).items()]
NON_FINITE = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308]


def test_the_schema_has_numeric_keys_to_check():
    assert len(NUMERIC) > 60  # the generator found the schema's numbers (a new key joins by itself)


@pytest.mark.parametrize("key, kind, type_", NUMERIC)
def test_every_number_must_be_finite_and_in_range(key, kind, type_):
    for bad in NON_FINITE:
        cfg = copy.deepcopy(BASE)
        if "int" in type_:  # an integer key cannot hold nan: the command line is where it is refused
            with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
                check_overrides([f"{key}={bad!r}"])
            continue
        OmegaConf.update(cfg, key, [bad] if kind == "list" else bad, merge=False)
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            validate(cfg)


BOOLEANS = [f"{g}.{f.name}" for g, schema in GROUPS if g != "experiment.batch" for f in fields(schema)
            if str(f.type) == "bool"]


@pytest.mark.parametrize("key", BOOLEANS)
def test_booleans_are_booleans(key):
    for bad in ("2", "0", "yes", "maybe"):
        with pytest.raises(ConfigError, match="must be true or false"):
            check_overrides([f"{key}={bad}"])
    check_overrides([f"{key}=true", f"{key}=false"])


@pytest.mark.parametrize("argv, message", [
    (["scene.rang_m=5"], "did you mean scene.range_m"),
    (["system=thesis_simulatoin"], "did you mean 'thesis_simulation'"),
    (["receiver=square"], "the options are envelope, iq"),
    (["reciever=iq"], "unknown key or config group .*; did you mean 'receiver'"),
    (["sim.trials=1.5"], "must be an integer"),
    (["sim.pulses=ten"], "must be an integer"),
    (["system.lo_power_w=one"], "must be a number"),
])
def test_command_line_mistakes_get_torchladars_message_first(argv, message):
    with pytest.raises(ConfigError, match=message):
        check_overrides(argv)


@pytest.mark.parametrize("value, message", [
    ("[{range_m:600000,input_power_dbm:-95,foo:1}]",
     r"^scene.targets\[0\].foo is not a key of a target; valid: range_m, input_power_dbm, reflectivity, "),
    ("[{range_m:600000},{range_m:600001,input_powr_dbm:-95}]",
     r"^scene.targets\[1\].input_powr_dbm is not a key of a target; did you mean scene.targets\[1\].input_power_dbm\? "
     r"valid: range_m, "),
])
def test_a_targets_unknown_field_is_named_before_hydra(value, message):
    """A field of a ``scene.targets`` entry (``TargetConfig``, the schema's only list of structured entries) is
    checked as a key is: one line with the entry's index, the nearest field and the valid ones (Hydra's own
    message was "Could not override 'scene.targets'", exit 1)."""
    with pytest.raises(ConfigError, match=message):
        check_overrides(["receiver=iq", f"scene.targets={value}"])
    check_overrides(["scene.targets=[]", "scene.targets=[{range_m:600000,input_power_dbm:-95,model:glint}]"])
    check_overrides(["scene.targets=[{range_m:1,foo:1}],[]"])  # a sweep is Hydra's to expand


def test_the_memory_refusal_states_keep_spectra_as_set():
    """The refusal says what ``sim.keep_spectra`` is, and advises streaming only where the spectra are kept
    and take memory: budget's 10^12 trials fill its read-out, not kept spectra (it keeps none)."""
    from torchladar.resources import GB, check_held

    machine = (64 * GB, "RAM")
    with pytest.raises(ConfigError) as err:  # budget, sim.keep_spectra = null: nothing held, the read-out is all
        check_held(2, 0.0, 1e7 * GB, machine, True, None, 0.0)
    assert "keep_spectra" not in str(err.value) and "1e+07 GB at the end with the read-out" in str(err.value)
    with pytest.raises(ConfigError, match=r"sim.keep_spectra = true\).*or sim.keep_spectra = null or false"):
        check_held(2, 3 * GB, 3 * GB, machine, True, True, 3 * GB)
    with pytest.raises(ConfigError, match=r"sim.keep_spectra = null: kept.*or sim.keep_spectra = false \(stream"):
        check_held(2, 1 * GB, 3 * GB, machine, True, None, 1 * GB)


@pytest.mark.parametrize("override, message", [
    ("sim.fidelity=passbnd", "must be one of passband, if, baseband, beat, rician, budget, auto; did you mean 'passband'?"),
    ("receiver.estimator=candn", "did you mean 'candan'?"),
    ("receiver.detector=envlope", "must be one of envelope, iq; did you mean 'envelope'?"),
    ("receiver.cfar.method=os_", "did you mean 'os'?"),
])
def test_a_misspelt_choice_gets_the_nearest_option(override, message):
    with pytest.raises(ConfigError) as err:
        validate(compose([override]))
    assert str(err.value).endswith(message)


def test_a_choice_far_from_every_option_gets_no_guess():
    with pytest.raises(ConfigError) as err:
        validate(compose(["receiver.detector=xyz"]))
    assert str(err.value).endswith("must be one of envelope, iq")


def test_a_users_config_directory_may_add_options():
    check_overrides(["--config-dir", "/somewhere", "system=my_laser"])
    check_overrides(["system=thesis_link_budget,thesis_simulation", "-m"])  # a sweep is Hydra's to expand


@pytest.mark.parametrize("overrides, key", [
    (["system=schema"], "system.name"),
    (["scene.phase_rad=nan"], "scene.phase_rad"),
    (["system.chirp_phase_rad=inf"], "system.chirp_phase_rad"),
    (["system.polarization_angle_rad=nan"], "system.polarization_angle_rad"),
    (["system.optical_amplifier_gain_db=1e6"], "system.optical_amplifier_gain_db"),
    (["budget.electron_charge_c=inf"], "budget.electron_charge_c"),
    (["scene.input_power_dbm=-1e308"], "scene.input_power_dbm"),
    (["system.lo_power_w=1e308"], "system.lo_power_w"),
    (["experiment=lo_snr", "experiment.lo_powers_w=[inf]"], "experiment.lo_powers_w"),
    (["experiment=batch_sweep", "experiment.batch.input_power_dbm=[nan,-80]"], "experiment.batch.input_power_dbm"),
])
def test_the_reviews_bad_inputs_are_configuration_errors(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(compose(overrides))


def test_cuda_without_a_gpu_is_a_configuration_error():
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is here")
    with pytest.raises(ConfigError, match="no CUDA device"):
        validate(compose(["sim.device=cuda"]))


# ------------------------------------------------------------------------- the corpus
# Each entry: a command line (as the user types it after ``python -m torchladar``) and the key its
# configuration error must start with. All of them stop at validation or at the resource plan,
# before anything is computed or written.
CORPUS = [
    # the physics across fields (torchladar.validation.validate_chain, validate_nyquist, validate_scene)
    ("system.chirp_start_hz=500e6 system.lpf1_hz=800e6", "system.bpf1_low_hz"),  # the review's reproducer
    ("system.chirp_start_hz=500e6 system.lpf1_hz=800e6 sim.fidelity=beat", "system.bpf1_low_hz"),
    ("system.chirp_start_hz=500e6 system.lpf1_hz=800e6 receiver=iq", "system.bpf1_low_hz"),
    ("system.bpf1_high_hz=900e6", "system.bpf1_high_hz"),
    ("system.bpf1_low_hz=300e6", "system.bpf1_low_hz"),
    ("system.if_offset_hz=400e6", "system.bpf1_low_hz"),
    ("system.chirp_bandwidth_hz=500e6 system.lpf1_hz=700e6", "system.bpf1_low_hz"),
    ("system.bpf2_low_hz=3.3e9", "system.bpf2_low_hz"),
    ("system.bpf2_high_hz=3.9e9", "system.bpf2_high_hz"),
    ("system.upconversion_hz=2.8e9", "system.bpf2_low_hz"),
    ("system.upconversion_hz=3.2e9", "system.bpf2_high_hz"),
    ("system.bpf2_low_hz=2.5e9", "system.bpf2_low_hz"),  # lets the difference products through
    ("system.lpf1_hz=7e9", "system.lpf1_hz"),  # passes the rectifier's second harmonic
    ("system.lpf1_hz=300e6", "system.lpf1_hz"),  # does not pass the chirp
    ("system.lpf2_hz=150e6", "system.lpf2_hz"),  # passes the dechirp's sum terms
    ("system.lpf2_hz=300e3", "system.lpf2_hz"),  # a range window of 12 bins
    ("sim.passband_sample_rate_hz=1.5e9 sim.fidelity=beat", "sim.passband_sample_rate_hz"),  # dechirp aliases
    ("sim.passband_sample_rate_hz=8e9", "system.bpf2_high_hz"),  # BPF2 at the Nyquist frequency
    ("sim.passband_sample_rate_hz=7e9", "system.bpf2_high_hz"),
    ("sim.passband_sample_rate_hz=8.02e9", "sim.passband_sample_rate_hz"),  # the harmonic aliases into LPF1
    ("sim.passband_carrier_hz=1e9", "sim.passband_carrier_hz"),
    ("sim.passband_carrier_hz=4.5e9", "sim.passband_sample_rate_hz"),
    ("sim.fidelity=baseband sim.baseband_sample_rate_hz=5e8", "sim.baseband_sample_rate_hz"),
    ("sim.fidelity=baseband sim.baseband_sample_rate_hz=8e8", "sim.baseband_sample_rate_hz"),
    ("sim.fidelity=baseband sim.baseband_sample_rate_hz=1.23456789e9", "sim.baseband_sample_rate_hz"),
    ("scene.gate_m=0", "scene.range_m"),  # a zero gate is valid, but 600 km is far outside its window
    ("scene.range_m=10 scene.gate_m=20", "scene.range_m"),
    ("scene.gate_m=-1", "scene.gate_m"),
    ("scene.gate_m=590e3", "scene.range_m"),
    ("scene.gate_m=600e3", "scene.range_m"),
    ("impairments.target_velocity_m_s=400", "impairments.target_velocity_m_s"),
    ("receiver=iq impairments.target_velocity_m_s=5", "impairments.target_velocity_m_s"),
    ("system.pri_s=1e-6", "system.pri_s"),
    # resources (torchladar.resources), refused before any compute
    ("sim.trials=1000000000000 sim.keep_spectra=true", "sim.max_memory_gb"),
    ("sim.trials=100000000 sim.fidelity=beat sim.keep_spectra=true", "sim.max_memory_gb"),
    ("sim.trials=100000000 sim.fidelity=beat sim.taps=[presum_fft]", "sim.max_memory_gb"),
    ("sim.keep_spectra=2", "sim.keep_spectra"),
    ("sim.exact_mean=1", "sim.exact_mean"),
    ("sim.per_trial_file=yes_please", "sim.per_trial_file"),
    ("sim.trials=1000000000000 sim.fidelity=budget", "sim.max_memory_gb"),
    ("sim.max_memory_gb=1e6", "sim.max_memory_gb"),
    ("sim.max_memory_gb=1e5 sim.fidelity=beat", "sim.max_memory_gb"),
    ("sim.taps=[z] sim.trials=10000", "sim.max_memory_gb"),
    ("sim.max_memory_gb=1e-6", "sim.max_memory_gb"),
    ("sim.max_runtime_s=1 sim.trials=1000", "sim.max_runtime_s"),
    ("sim.max_runtime_s=1 sim.pulses=1000000000", "sim.max_runtime_s"),
    ("sim.max_runtime_s=3600 sim.pulses=1000000", "sim.max_runtime_s"),
    ("sim.max_runtime_s=60 sim.fidelity=baseband sim.trials=100000", "sim.max_runtime_s"),
    ("sim.max_runtime_s=0", "sim.max_runtime_s"),
    ("sim.max_runtime_s=-5", "sim.max_runtime_s"),
    ("sim.max_runtime_s=nan", "sim.max_runtime_s"),
    ("sim.max_runtime_s=inf", "sim.max_runtime_s"),
    # resolvers: the environment only when the user opts in
    ("system.name=${oc.env:HOME}", "system.name"),
    ("scene.name=${oc.env:USER,nobody}", "scene.name"),
    ("receiver.name='${oc.decode:${oc.env:SHELL}}'", "receiver.name"),  # nested, quoted
    ("sim.name=prefix_${oc.env:PATH}", "sim.name"),
    # booleans are booleans
    ("system.rf_amplifier=2", "system.rf_amplifier"),
    ("system.rf_amplifier=yes", "system.rf_amplifier"),
    ("sim.plots=1", "sim.plots"),
    ("sim.resume=0", "sim.resume"),
    ("sim.thermal_noise=on", "sim.thermal_noise"),
    ("sim.shot_noise=maybe", "sim.shot_noise"),
    ("sim.decimate_dechirp=2", "sim.decimate_dechirp"),
    ("budget.near_field=no", "budget.near_field"),
    ("experiment.thesis_units=3", "experiment.thesis_units"),
    ("sim.allow_env=1", "sim.allow_env"),
    # integers
    ("sim.trials=1.5", "sim.trials"),
    ("sim.pulses=ten", "sim.pulses"),
    ("sim.seed=-1", "sim.seed"),
    ("sim.trials=0", "sim.trials"),
    ("sim.pulses=-3", "sim.pulses"),
    ("system.filter_order=0", "system.filter_order"),
    ("system.filter_order=100", "system.filter_order"),
    ("sim.pilot_pulses=1", "sim.pilot_pulses"),
    ("impairments.phase_noise_grid=8", "impairments.phase_noise_grid"),
    ("experiment.trials_per_point=0", "experiment.trials_per_point"),
    ("experiment.pulses_list=[0]", "experiment.pulses_list"),
    ("experiment.pulses_list=[1.5]", "experiment.pulses_list"),
    # list elements
    ("experiment=lo_snr experiment.lo_powers_w=[inf]", "experiment.lo_powers_w"),
    ("experiment.lo_powers_w=[-1e-3]", "experiment.lo_powers_w"),
    ("experiment.lo_powers_w=[0]", "experiment.lo_powers_w"),
    ("experiment.modulation_indices=[1.5]", "experiment.modulation_indices"),
    ("experiment.modulation_indices=[0]", "experiment.modulation_indices"),
    ("experiment.neps_w_rthz=[-1]", "experiment.neps_w_rthz"),
    ("experiment.input_powers_dbm=[nan]", "experiment.input_powers_dbm"),
    ("experiment.input_powers_dbm=[400]", "experiment.input_powers_dbm"),
    ("experiment.snrs_db=[inf]", "experiment.snrs_db"),
    ("experiment.search_dbm=[-40,-110]", "experiment.search_dbm"),
    ("experiment.search_dbm=[-110]", "experiment.search_dbm"),
    ("experiment.ranges_m=[0]", "experiment.ranges_m"),
    ("experiment.linewidths_hz=[-5]", "experiment.linewidths_hz"),
    ("experiment.d_over_r0=[-1]", "experiment.d_over_r0"),
    ("experiment.velocities_m_s=[nan]", "experiment.velocities_m_s"),
    ("experiment=batch_sweep experiment.batch.input_power_dbm=[nan,-80]", "experiment.batch.input_power_dbm"),
    ("experiment=batch_sweep experiment.batch.lo_power_w=[inf,1e-3]", "experiment.batch.lo_power_w"),
    ("experiment=batch_sweep experiment.batch.lo_power_w=[0,1e-3]", "experiment.batch.lo_power_w"),
    ("experiment=batch_sweep experiment.batch.nep_w_rthz=[-1e-12]", "experiment.batch.nep_w_rthz"),
    ("experiment=batch_sweep experiment.batch.modulation_index=[1.2]", "experiment.batch.modulation_index"),
    ("experiment.pd_target=1.5", "experiment.pd_target"),
    ("experiment.pd_target=0", "experiment.pd_target"),
    ("experiment.receivers=[square]", "experiment.receivers"),
    ("experiment.estimators=[guess]", "experiment.estimators"),
    ("experiment.impairment=blur", "experiment.impairment"),
    # choices and what a level can do
    ("sim.fidelity=warp", "sim.fidelity"),
    ("sim.dtype=float16", "sim.dtype"),
    ("sim.device=tpu", "sim.device"),
    ("system.modulation=phase", "system.modulation"),
    ("system.chirp_direction=sideways", "system.chirp_direction"),
    ("system.filter_shape=chebyshev", "system.filter_shape"),
    ("receiver.detector=square", "receiver.detector"),
    ("receiver.integration=partial", "receiver.integration"),
    ("receiver.estimator=guess", "receiver.estimator"),
    ("budget.solid_angle=sphere", "budget.solid_angle"),
    ("impairments.target=ghost", "impairments.target"),
    ("receiver.integration=noncoherent", "receiver.integration"),  # needs the parabolic estimator
    ("sim.taps=[nonsense]", "sim.taps"),
    ("receiver=iq sim.taps=[z3gig]", "sim.taps"),
    ("sim.fidelity=budget sim.taps=[z]", "sim.taps"),
    ("system.chirp_direction=up_down sim.pulses=1", "system.chirp_direction"),
    ("system.chirp_direction=up_down sim.fidelity=budget", "system.chirp_direction"),
    ("sim.fidelity=rician receiver=iq", "sim.fidelity"),
    ("sim.fidelity=auto impairments.target=speckle", "sim.fidelity"),
    ("sim.fidelity=budget impairments.laser_linewidth_hz=5e3", "sim.fidelity"),
    # misspelt keys, unknown group options, the schema node
    ("scene.rang_m=5", "scene.rang_m"),
    ("system=thesis_simulatoin", "system"),
    ("receiver=square", "receiver"),
    ("sim.trails=5", "sim.trails"),
    ("budget=thesys", "budget"),
    ("system=schema", "system.name"),
    ("scene=schema", "scene.name"),
    ("+system.lo_pwer_w=1e-3", "system.lo_pwer_w"),
    # single values out of range
    ("system.lo_power_w=0", "system.lo_power_w"),
    ("system.lo_power_w=-1", "system.lo_power_w"),
    ("system.lo_power_w=1e308", "system.lo_power_w"),
    ("system.modulation_index=0", "system.modulation_index"),
    ("system.modulation_index=1.5", "system.modulation_index"),
    ("system.system_efficiency=1.2", "system.system_efficiency"),
    ("system.nep_w_rthz=-1e-12", "system.nep_w_rthz"),
    ("system.wavelength_m=0", "system.wavelength_m"),
    ("system.transmit_power_w=-1", "system.transmit_power_w"),
    ("system.aperture_diameter_m=0", "system.aperture_diameter_m"),
    # radius 1/6 of the 600 km range: past the small angle of eq. 3-2's Lambertian fraction
    ("system.aperture_diameter_m=2e5", "system.aperture_diameter_m"),
    ("system.aperture_diameter_m=1e30", "system.aperture_diameter_m"),  # P_r 2e47 W, then NaN
    ("system.chirp_bandwidth_hz=0", "system.chirp_bandwidth_hz"),
    ("system.pulse_length_s=0", "system.pulse_length_s"),
    ("system.responsivity_a_w=-0.7", "system.responsivity_a_w"),
    ("system.dark_current_a=-1e-9", "system.dark_current_a"),
    ("system.load_resistance_ohm=0", "system.load_resistance_ohm"),
    ("system.rf_amplifier_noise_figure_db=-1", "system.rf_amplifier_noise_figure_db"),
    ("system.optical_amplifier_gain_db=1e6", "system.optical_amplifier_gain_db"),
    ("system.optical_amplifier_gain_db=nan", "system.optical_amplifier_gain_db"),
    ("system.rf_amplifier_gain_db=inf", "system.rf_amplifier_gain_db"),
    ("system.chirp_phase_rad=inf", "system.chirp_phase_rad"),
    ("system.polarization_angle_rad=nan", "system.polarization_angle_rad"),
    ("scene.reflectivity=0", "scene.reflectivity"),
    ("scene.reflectivity=1.5", "scene.reflectivity"),
    ("scene.extinction_per_m=-1", "scene.extinction_per_m"),
    ("scene.input_power_dbm=100", "scene.input_power_dbm"),
    ("scene.input_power_dbm=-1e308", "scene.input_power_dbm"),
    ("scene.phase_rad=nan", "scene.phase_rad"),
    ("scene.fried_parameter_m=0", "scene.fried_parameter_m"),
    ("scene.range_m=0", "scene.range_m"),
    ("receiver.detection_pfa=1.5", "receiver.detection_pfa"),
    ("receiver.detection_pfa=0", "receiver.detection_pfa"),
    ("sim.tolerance_db=0", "sim.tolerance_db"),
    ("budget.aperture_constant=0", "budget.aperture_constant"),
    ("budget.coherent_factor=-1", "budget.coherent_factor"),
    ("budget.electron_charge_c=inf", "budget.electron_charge_c"),
    ("budget.electron_charge_c=-1.6e-19", "budget.electron_charge_c"),
    ("budget.incoherent_shot_current_a=inf", "budget.incoherent_shot_current_a"),
    ("budget.coherent_shot_current_a=0", "budget.coherent_shot_current_a"),
    ("impairments.rician_k=-1", "impairments.rician_k"),
    ("impairments.speckle_correlation=1.5", "impairments.speckle_correlation"),
    ("impairments.laser_linewidth_hz=-1", "impairments.laser_linewidth_hz"),
    ("impairments.platform_velocity_m_s=1e7", "impairments.platform_velocity_m_s"),
    # the LO's RIN and the balanced pair (docs/physics.md, section 5)
    ("system.lo_rin_db_hz=-90", "system.lo_rin_db_hz"),  # noisier than any laser it models
    ("system.lo_rin_db_hz=-1e3", "system.lo_rin_db_hz"),
    ("system.lo_rin_db_hz=nan", "system.lo_rin_db_hz"),
    ("receiver.cmrr_db=-3", "receiver.cmrr_db"),
    ("receiver.cmrr_db=150 receiver.balanced=true", "receiver.cmrr_db"),
    ("receiver.balanced=maybe", "receiver.balanced"),
    # the chirp nonlinearity (docs/physics.md, section 6)
    ("system.chirp_nonlinearity_model=cubic", "system.chirp_nonlinearity_model"),
    ("system.chirp_nonlinearity_hz=-1", "system.chirp_nonlinearity_hz"),
    ("system.chirp_nonlinearity_hz=nan", "system.chirp_nonlinearity_hz"),
    ("system.chirp_nonlinearity_model=polynomial system.chirp_nonlinearity_hz=1e8", "system.chirp_nonlinearity_hz"),  # over B/4
    ("system.chirp_nonlinearity_model=polynomial system.chirp_nonlinearity_hz=6e7 system.chirp_start_hz=7e7",
     "system.chirp_nonlinearity_hz"),  # the chirp's lowest frequency under LPF2
    ("system.chirp_nonlinearity_order=4", "system.chirp_nonlinearity_order"),
    ("system.chirp_nonlinearity_order=1", "system.chirp_nonlinearity_order"),
    ("system.chirp_nonlinearity_period_s=0", "system.chirp_nonlinearity_period_s"),
    ("system.chirp_nonlinearity_period_s=inf", "system.chirp_nonlinearity_period_s"),
    ("system.chirp_nonlinearity_model=sinusoidal system.chirp_nonlinearity_period_s=1e-9", "system.chirp_nonlinearity_period_s"),
    ("system.reference_correction=maybe", "system.reference_correction"),
    ("system.chirp_nonlinearity_model=sinusoidal sim.fidelity=beat receiver=iq", "system.chirp_nonlinearity_model"),
    ("system.chirp_nonlinearity_model=polynomial sim.fidelity=budget", "system.chirp_nonlinearity_model"),
    ("system.chirp_nonlinearity_model=polynomial sim.fidelity=rician", "system.chirp_nonlinearity_model"),
    ("experiment=chirp_nonlinearity system.chirp_nonlinearity_model=none", "system.chirp_nonlinearity_model"),
    # the ADC (docs/physics.md, section 7)
    ("receiver.adc_bits=0", "receiver.adc_bits"),
    ("receiver.adc_bits=25", "receiver.adc_bits"),
    ("receiver.adc_bits=-3", "receiver.adc_bits"),
    ("receiver.adc_full_scale_a=0", "receiver.adc_full_scale_a"),
    ("receiver.adc_full_scale_a=-1e-6", "receiver.adc_full_scale_a"),
    ("receiver.adc_full_scale_a=inf", "receiver.adc_full_scale_a"),
    ("receiver.adc_rate_hz=1e7", "receiver.adc_rate_hz"),  # below 2*lpf2_hz
    ("receiver.adc_rate_hz=2.14e7", "receiver.adc_rate_hz"),  # 2*lpf2_hz exactly: the Nyquist bin in the window
    ("receiver.adc_rate_hz=1e15", "receiver.adc_rate_hz"),
    ("receiver.adc_rate_hz=nan", "receiver.adc_rate_hz"),
    ("receiver.adc_bits=12 sim.fidelity=beat", "receiver.adc_bits"),
    ("receiver.adc_bits=12 sim.fidelity=beat receiver=iq", "receiver.adc_bits"),
    ("receiver.adc_bits=12 sim.fidelity=rician", "receiver.adc_bits"),
    ("experiment=adc experiment.adc_bits=[0]", "experiment.adc_bits"),
    ("experiment=adc experiment.adc_loadings=[-1.0]", "experiment.adc_loadings"),
    ("experiment=adc experiment.adc_loading=0", "experiment.adc_loading"),
    ("experiment=adc sim.fidelity=beat", "sim.fidelity"),
    ("experiment=adc receiver.adc_bits=null", "receiver.adc_bits"),
    # the second fuzzing review: a hang, an overflow, a runaway mean, a band with no beat, empty experiment lists
    ("sim.fidelity=beat sim.passband_sample_rate_hz=1e30", "sim.passband_sample_rate_hz"),
    ("sim.fidelity=budget sim.passband_sample_rate_hz=1e17", "sim.passband_sample_rate_hz"),
    ("sim.fidelity=baseband sim.baseband_sample_rate_hz=1e30", "sim.baseband_sample_rate_hz"),
    ("sim.fidelity=rician sim.baseband_sample_rate_hz=1.25e12", "sim.max_memory_gb"),
    ("sim.fidelity=rician system.receiver_bandwidth_hz=2e8", "system.receiver_bandwidth_hz"),
    ("sim.fidelity=budget system.receiver_bandwidth_hz=8e5", "system.receiver_bandwidth_hz"),
    ("sim.fidelity=auto receiver=iq system.receiver_bandwidth_hz=1e8", "system.receiver_bandwidth_hz"),
    ("experiment=excess_pulse experiment.ranges_m=[]", "experiment.ranges_m"),
    ("scene.targets=[{input_power_dbm:-80}]", "scene.targets[0].range_m"),
    ("experiment=adc experiment.adc_bits=[] experiment.adc_loadings=[]", "experiment.adc_bits"),
    ("experiment=batch_sweep experiment.batch.input_power_dbm=[] experiment.batch.lo_power_w=[] "
     "experiment.batch.nep_w_rthz=[] experiment.batch.modulation_index=[]", "experiment.batch.input_power_dbm"),
]

#: what a configuration error says besides the key and its value: the range, the inequality or the fix
RANGE_WORDS = ("must", "need", "is too small", "is exceeded", "unset", "the options are", "unknown key", "is invalid")


def refusal(argv: list[str]) -> str:
    """The configuration error the command line ``argv`` gets, on the path the application takes
    (overrides checked, composed, validated, the run planned), or a test failure if it gets
    anything else (a traceback) or nothing."""
    from torchladar.simulator import Simulator

    try:
        check_overrides(argv)
        cfg = compose(argv + ["sim.plots=false"])
        validate(cfg)
        if cfg.experiment.name == "none":
            Simulator.from_config(cfg)
    except ConfigError as err:
        return str(err)
    except Exception as err:  # noqa: BLE001 - any other exception is a traceback for the user
        pytest.fail(f"{argv}: {type(err).__name__} instead of a configuration error: {err}")
    pytest.fail(f"{argv} was accepted")


def test_the_corpus_has_150_distinct_bad_inputs():
    assert len({line for line, _ in CORPUS}) == len(CORPUS) >= 150


@pytest.mark.parametrize("line, key", CORPUS)
def test_every_bad_input_is_a_clean_configuration_error(line, key):
    msg = refusal(line.split())
    assert msg.startswith(key), msg  # the key first ...
    assert msg.startswith((f"{key} = ", f"{key} is unset", f"{key}, ", f"{key}[")), msg  # ... then its value
    assert any(w in msg for w in RANGE_WORDS), msg  # ... and what is allowed


def test_the_reproducer_names_the_failing_inequality():
    msg = refusal(["system.chirp_start_hz=500e6", "system.lpf1_hz=800e6", "sim.fidelity=beat"])
    assert "need system.bpf1_low_hz <= f_IF - f_stop, but 1.6e+08 <= -1.6e+08 Hz fails" in msg
    assert "system.if_offset_hz" in msg and "system.chirp_start_hz + system.chirp_bandwidth_hz" in msg


def test_a_large_aperture_is_refused_only_where_the_link_equation_sets_the_power():
    """eq. 3-2's small angle (radius <= 0.1 R) binds only a scene whose power comes from it."""
    validate(compose(["system.aperture_diameter_m=1.2e5"]))  # radius 0.1 R at 600 km: the limit
    validate(compose(["system.aperture_diameter_m=2e5", "scene.input_power_dbm=-80"]))
    with pytest.raises(ConfigError, match=r"0\.167 times scene\.range_m"):
        validate(compose(["system.aperture_diameter_m=2e5"]))


def test_environment_values_are_allowed_when_the_user_opts_in(monkeypatch):
    monkeypatch.setenv("TORCHLADAR_TEST_NAME", "from_the_environment")
    cfg = compose(["system.name=${oc.env:TORCHLADAR_TEST_NAME}", "sim.allow_env=true"])
    validate(cfg)
    assert cfg.system.name == "from_the_environment"
    validate(compose(["system.name=\\${oc.env:HOME}"]))  # an escaped interpolation is plain text


# ------------------------------------------------------------------ the property test
EXTREMES = [float("nan"), float("inf"), float("-inf"), 0.0, -1.0, 1e308, -1e308]


def _accepted_run_is_whole(cfg, key: str) -> None:
    """A value validation accepts must give a run that plans and completes: the closed form (fast)
    through the link budget, the simulator and the results, all finite."""
    import json

    from torchladar.app import run

    if key.startswith("experiment."):
        return  # the plain scene does not read the experiments' lists (validated above)
    OmegaConf.update(cfg, "sim.fidelity", "budget", merge=False)
    try:
        validate(cfg)
        results = run(cfg, None, echo=lambda *a: None)
    except ConfigError:
        return  # refused at the closed form's own checks: still a clean error
    json.dumps(results, allow_nan=False)  # no NaN or Inf reaches results.json


@pytest.mark.parametrize("key, kind, type_", NUMERIC)
def test_every_numeric_key_at_the_extremes_is_refused_or_runs(key, kind, type_):
    """Each value is a configuration error naming the key, or valid; the first valid one of a key
    is run (the closed form) to the end, its results finite."""
    ran = False
    for bad in EXTREMES:
        cfg = copy.deepcopy(BASE)
        if "int" in type_ and not (math.isfinite(bad) and abs(bad) < 1e300):
            with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
                check_overrides([f"{key}={bad!r}"])
            continue
        value = int(bad) if "int" in type_ else bad
        OmegaConf.update(cfg, key, [value] if kind == "list" else value, merge=False)
        try:
            validate(cfg)
        except ConfigError as err:
            assert key in str(err) or key.rsplit(".", 1)[0] in str(err), str(err)
            continue
        if not ran:
            _accepted_run_is_whole(cfg, key)
            ran = True
