"""Every config option composes; bad values are rejected at construction, naming the key."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf
from omegaconf.errors import ValidationError

from torchladar.app import CONF_DIR, compose, run
from torchladar.config import ConfigError, read_once
from torchladar.validation import validate
from torchladar.simulator import Simulator

#: the config module as package resources: what an installed (non-editable) torchladar reads
CONF = resources.files("torchladar.conf")
#: the config groups of torchladar's own schema (``hydra/`` holds Hydra's launcher options)
GROUPS = ["system", "scene", "receiver", "sim", "budget", "impairments", "experiment"]


def _options(group: str) -> list[str]:
    return sorted(f.name.removesuffix(".yaml") for f in CONF.joinpath(group).iterdir()
                  if f.is_file() and f.name.endswith(".yaml"))


def test_config_module_is_package_data():
    assert CONF.joinpath("__init__.py").is_file() and CONF.joinpath("config.yaml").is_file()
    groups = sorted(f.name for f in CONF.iterdir() if f.is_dir() and f.name != "__pycache__")
    assert groups == sorted(GROUPS + ["hydra"])
    assert _options("hydra/launcher") == ["local", "slurm"]
    assert CONF_DIR == Path(str(CONF)) and CONF_DIR.parent.name == "torchladar"


def test_compose_searches_the_package():
    """compose() (and the app, ``pkg://torchladar.conf``) read the package, not a directory beside it."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    from torchladar.app import CONF_MODULE

    with initialize_config_module(config_module=CONF_MODULE, version_base="1.3"):
        cfg = hydra_compose(config_name="config", return_hydra_config=True)
    sources = [dict(s) for s in cfg.hydra.runtime.config_sources]
    assert {"path": "torchladar.conf", "schema": "pkg", "provider": "main"} in sources
    assert not [s for s in sources if s["schema"] == "file"]


@pytest.mark.parametrize("group", GROUPS)
def test_every_option_composes(group):
    options = _options(group)
    assert options, f"no options in torchladar/conf/{group}/"
    for option in options:
        cfg = compose([f"{group}={option}"])
        validate(cfg)
        if group == "experiment":  # the impairment_<x> options are one experiment, "impairments"
            assert cfg.experiment.name == option or (
                cfg.experiment.name == "impairments" and option == f"impairment_{cfg.experiment.impairment}")
        else:
            assert cfg[group].name == option
        # the typed config built from the resolved content is OmegaConf's, to the type of every value
        assert repr(read_once(cfg, validate(cfg))) == repr(OmegaConf.to_object(cfg))


def test_the_typed_config_from_content_holds_lists_of_targets_and_dicts():
    cfg = compose(["system=thesis_simulation", "scene.gate_m=10",
                   "scene.targets=[{range_m:100,input_power_dbm:-70},{range_m:101,input_power_dbm:-72}]",
                   "+receiver.chain.stages={lpf2:{_target_:torchladar.stages.BandPass,low_hz:1.0,high_hz:2.0}}"])
    typed, reference = read_once(cfg, validate(cfg)), OmegaConf.to_object(cfg)
    assert typed == reference and repr(typed) == repr(reference)
    assert type(typed.scene.targets[1]).__name__ == "TargetConfig"
    assert type(typed.receiver.chain.stages["lpf2"]) is dict


def test_a_seed_sweep_is_validated_for_its_seed():
    validate(compose(["sim.seed=3"]))
    with pytest.raises(ConfigError, match="sim.seed.*integer >= 0"):  # the other keys were found valid with seed 3
        validate(compose(["sim.seed=-1"]))
    with pytest.raises(ConfigError, match="sim.seed.*-1e30"):
        validate(compose(["sim.seed=10000000000000000000000000000000000"]))


def test_a_users_config_directory_adds_options(tmp_path):
    (tmp_path / "system").mkdir()
    (tmp_path / "system" / "my_system.yaml").write_text(
        "defaults:\n  - thesis_link_budget\nname: my_system\nlo_power_w: 2.0e-3\n")
    cfg = compose([f"hydra.searchpath=[file://{tmp_path}]", "system=my_system"])
    validate(cfg)
    assert (cfg.system.name, cfg.system.lo_power_w) == ("my_system", 2e-3)
    assert cfg.system.responsivity_a_w == compose().system.responsivity_a_w  # the rest: the package's


def test_thesis_parameter_sets():
    ch3 = compose(["system=thesis_link_budget"]).system
    sim53 = compose(["system=thesis_simulation"]).system
    assert (ch3.responsivity_a_w, ch3.lo_power_w) == (0.7, 1e-3)
    assert (sim53.responsivity_a_w, sim53.lo_power_w, sim53.modulation_index) == (1.0, 0.5e-3, 0.9)


BAD = [
    # (override, key named in the message)
    ("sim.passband_sample_rate_hz=5e9", "sim.passband_sample_rate_hz"),  # too low for the 2 GHz carrier
    ("system.bpf2_high_hz=5.5e9", "system.bpf2_high_hz"),  # above Nyquist
    ("system.bpf1_low_hz=1.2e9", "system.bpf1_low_hz"),  # low above high
    ("system.bpf2_low_hz=4.1e9", "system.bpf2_low_hz"),
    ("system.if_offset_hz=1.1e9", "system.if_offset_hz"),  # LO offset outside BPF1
    ("scene.range_m=600500", "scene.range_m"),  # outside the gate's beat window
    ("scene.range_m=599800", "scene.range_m"),  # before the gate
    ("sim.trials=0", "sim.trials"),
    ("sim.pulses=0", "sim.pulses"),
    ("system.lo_power_w=-1e-3", "system.lo_power_w"),
    ("system.transmit_power_w=0", "system.transmit_power_w"),
    ("system.aperture_diameter_m=-1", "system.aperture_diameter_m"),
    ("system.chirp_bandwidth_hz=0", "system.chirp_bandwidth_hz"),
    ("system.receiver_bandwidth_hz=0", "system.receiver_bandwidth_hz"),
    ("system.modulation_index=0", "system.modulation_index"),
    ("system.modulation_index=1.5", "system.modulation_index"),
    ("system.system_efficiency=1.2", "system.system_efficiency"),
    ("system.nep_w_rthz=-1e-12", "system.nep_w_rthz"),
    ("system.modulation=phase", "system.modulation"),
    ("system.lpf2_hz=150e6", "system.lpf2_hz"),
    ("receiver.detector=square", "receiver.detector"),
    ("sim.fidelity=warp", "sim.fidelity"),
    ("sim.dtype=float16", "sim.dtype"),
    ("sim.max_memory_gb=1e-6", "sim.max_memory_gb"),
    ("sim.taps=[nonsense]", "sim.taps"),
    ("scene.reflectivity=0", "scene.reflectivity"),
    ("scene.input_power_dbm=100", "scene.input_power_dbm"),
    ("budget.solid_angle=sphere", "budget.solid_angle"),
    ("system.pri_s=1e-6", "system.pri_s"),  # PRI shorter than the pulse
    ("system.filter_order=0", "system.filter_order"),
    ("scene.gate_m=-1", "scene.gate_m"),  # 0 is a valid gate (the reference at transmit time)
    ("system.upconversion_hz=5.5e9", "system.upconversion_hz"),  # above Nyquist
    ("sim.seed=-1", "sim.seed"),
    ("receiver.detection_pfa=1.5", "receiver.detection_pfa"),
    ("receiver.estimator=guess", "receiver.estimator"),
    ("experiment.pd_target=1.5", "experiment.pd_target"),
    ("system.lpf1_hz=300e6", "system.lpf1_hz"),  # does not pass the chirp
    ("system.chirp_start_hz=-1", "system.chirp_start_hz"),
]


def test_at_least_30_distinct_bad_inputs():
    assert len({o for o, _ in BAD}) >= 30 + 8  # plus the baseband/type/unknown-key cases below


@pytest.mark.parametrize("override,key", BAD + [
    ("sim.baseband_sample_rate_hz=5e8 sim.fidelity=baseband", "sim.baseband_sample_rate_hz"),
    ("sim.baseband_sample_rate_hz=1.23456789e9 sim.fidelity=baseband", "sim.baseband_sample_rate_hz"),
])
def test_bad_values_are_rejected_naming_the_key(override, key):
    cfg = compose(override.split() + ["sim.trials=1000000000" if "sim.trials" not in override else "sim.pulses=1"])
    with pytest.raises(ConfigError) as err:
        Simulator.from_config(cfg)  # validation runs before anything is allocated
    msg = str(err.value)
    assert msg.startswith(key + " = "), msg
    assert "invalid" in msg


def test_tap_not_in_this_receiver_is_rejected():
    with pytest.raises(ConfigError, match="sim.taps"):
        Simulator.from_config(compose(["receiver.detector=iq", "sim.taps=[z3gig]"]))


@pytest.mark.parametrize("override", ["system.lo_power_w=abc", "sim.trials=2.5", "system.no_such_key=1",
                                      "scene.rnage_m=5", "sim.taps=z"])
def test_wrong_type_or_unknown_key_is_a_composition_error(override):
    with pytest.raises((ConfigCompositionException, ValidationError)):
        compose([override])


def test_key_forced_in_with_plus_is_rejected_by_validation():
    with pytest.raises(ConfigError, match="system.no_such_key = 1 is invalid: unknown key"):
        validate(compose(["+system.no_such_key=1"]))


def test_run_writes_results_json_with_design_keys(tmp_path):
    cfg = compose(["sim.trials=2", "sim.pulses=2", "sim.plots=false"])
    results = run(cfg, tmp_path, echo=lambda *_: None)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["budget"] == results["budget"]
    for key in ["received_power_w", "snr_incoherent_db", "snr_coherent_db", "compression_gain_db",
                "integration_gain_db", "snr_final_db", "range_accuracy_m", "range_resolution_m"]:
        assert isinstance(on_disk["budget"][key], float)
    for key in ["fidelity", "detector", "trials", "pulses", "output_snr_db", "range_rmse_m", "range_bias_m",
                "detection_probability", "runtime_s", "stages"]:
        assert key in on_disk["simulation"]
    assert on_disk["simulation"]["trials"] == 2


def test_a_result_that_is_not_finite_is_written_as_null_and_named(tmp_path, caplog):
    """A realistic extinction over 600 km underflows the direct-detection signal current squared:
    its SNR is -inf dB, which JSON cannot hold; the run writes null there and says which keys."""
    cfg = compose(["sim.fidelity=budget", "sim.plots=false", "scene.extinction_per_m=3e-4"])
    with caplog.at_level("WARNING", logger="torchladar"):
        results = run(cfg, tmp_path, echo=lambda *_: None)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["budget"]["snr_incoherent_db"] is None and results["budget"]["snr_incoherent_db"] is None
    assert on_disk["complete"] is True
    assert any("budget.snr_incoherent_db" in r.getMessage() and "written as null" in r.getMessage()
               for r in caplog.records)


def test_budget_fidelity_gives_the_same_keys_in_closed_form(tmp_path):
    results = run(compose(["sim.fidelity=budget", "sim.plots=false"]), tmp_path, echo=lambda *_: None)
    full = run(compose(["sim.trials=2", "sim.pulses=1", "sim.plots=false"]), tmp_path, echo=lambda *_: None)
    assert set(results["simulation"]) == set(full["simulation"])
    assert results["simulation"]["fidelity"] == "budget"


@pytest.mark.slow
def test_cli_runs_and_reports_config_errors_cleanly(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "torchladar", "sim.trials=2", "sim.pulses=1",
                         f"hydra.run.dir={tmp_path}/run"], capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "run" / "results.json").read_text())["simulation"]["pulses"] == 1
    assert (tmp_path / "run" / "taps.png").exists() and (tmp_path / "run" / "range_spectrum.png").exists()
    bad = subprocess.run([sys.executable, "-m", "torchladar", "system.lo_power_w=-1",
                          f"hydra.run.dir={tmp_path}/bad"], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2
    assert "system.lo_power_w = -1" in bad.stderr and "Traceback" not in bad.stderr
    sweep = subprocess.run([sys.executable, "-m", "torchladar", "-m", "sim.fidelity=budget",
                            "system.lo_power_w=1e-4,1e-3", f"hydra.sweep.dir={tmp_path}/sweep"],
                           capture_output=True, text=True, timeout=600)
    assert sweep.returncode == 0, sweep.stderr
    assert len(list(Path(tmp_path / "sweep").glob("*/results.json"))) == 2


# the tests compose through tests/conftest.py's compose_fast: each choice of config groups once, the
# value overrides applied to a copy. It must give what Hydra's compose gives, failures included.
FAST_COMPOSE_CASES = [
    [],
    ["sim.trials=8", "sim.pulses=4"],
    ["sim.pulses=4", "system=thesis_simulation", "system.pulse_length_s=4e-6"],  # a value before its group
    ["experiment=scan", "experiment.scan_pixels=8", "receiver.cfar.guard=3"],
    ["receiver=iq", "receiver.window=hann", "scene.input_power_dbm=-80"],
    ["scene.targets=[{range_m:600000.0,input_power_dbm:-80},{range_m:600002.0,input_power_dbm:-83}]"],
    ["receiver.cfar={method:ca,train:8}"],  # a dict value on a node
    ["sim.taps=[mult,presum_fft]", "impairments.laser_linewidth_hz=1e3"],
    ["sim.trials=${sim.pulses}"],  # an interpolation, kept unresolved
    ["+sim.extra_note=hello"],  # an added key
    ["experiment=mdp_lo", "experiment.lo_powers_w=[5e-3]", "sim.fidelity=beat"],
]
FAST_COMPOSE_FAILURES = [
    ["sim.no_such_key=1"],  # not in the schema
    ["sim.trials=many"],  # the wrong type
    ["system=no_such_system"],  # no such option
    ["sim.trials="],  # empty value
    ["sim.trials=[1,2"],  # malformed
    ["~scene.input_power_dbm"],  # deleting a null value
]


@pytest.mark.parametrize("overrides", FAST_COMPOSE_CASES, ids=lambda o: " ".join(o) or "defaults")
def test_the_tests_compose_is_hydras(overrides):
    from omegaconf import OmegaConf

    from tests.conftest import _hydra_compose, compose_fast

    fast, hydra = compose_fast(overrides), _hydra_compose(overrides)
    assert OmegaConf.to_yaml(fast) == OmegaConf.to_yaml(hydra)
    assert OmegaConf.is_struct(fast) == OmegaConf.is_struct(hydra) is True
    assert OmegaConf.to_container(fast, resolve=True) == OmegaConf.to_container(hydra, resolve=True)


@pytest.mark.parametrize("overrides", FAST_COMPOSE_FAILURES, ids=" ".join)
def test_the_tests_compose_fails_as_hydras(overrides):
    from tests.conftest import _hydra_compose, compose_fast

    errors = []
    for fn in (compose_fast, _hydra_compose):
        with pytest.raises(Exception) as err:
            fn(overrides)
        errors.append((type(err.value), str(err.value)))
    assert errors[0] == errors[1]
