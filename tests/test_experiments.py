"""The chapter-5 experiments (torchladar.experiments, torchladar/conf/experiment/).

* every experiment config composes, and runs at a tiny size (CSV, JSON-safe results);
* the noise tables reproduce the thesis's printed columns with ``experiment.thesis_units=true``
  (to its printed precision, except its two typos) and the physical values by hand otherwise;
* the MDP search finds a known answer: the linear receiver at the beat level, whose Pd curve is
  Marcum's Q of the linear stretch SNR;
* Monte Carlo Pd of the linear receiver against Marcum's Q, and the measured false-alarm rate
  of noise-only runs, each within its confidence interval;
* the MDP helpers: the isotonic fit, and the per-power detection curve equals the batched one.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import torch

from torchladar import budget as lb
from torchladar.app import compose, run
from torchladar.validation import validate
from torchladar.constants import ELECTRON_CHARGE_C, SPEED_OF_LIGHT_M_S
from torchladar.detection import detection_probability_known_tone, marcum_q1, wilson_interval
from torchladar.estimation import detect
from torchladar.experiments import lo_snr, mdp, noise_tables
from torchladar.simulator import Simulator

NAMES = ("noise_tables", "lo_snr", "integration", "mdp_modulation", "mdp_nep", "mdp_lo", "range_accuracy", "lo_rin", "chirp_nonlinearity", "adc",
         "scan", "homodyne", "multimode", "fmcw", "excess_pulse")

#: tiny sizes: a few trials, one or two list values, the beat level
TINY = {
    "noise_tables": [],
    "lo_snr": [],
    "integration": ["experiment.trials_per_point=4", "experiment.pulses_list=[1,2]",
                    "experiment.input_powers_dbm=[-85.0]", "sim.fidelity=beat"],
    "mdp_modulation": ["experiment.trials_per_point=8", "experiment.modulation_indices=[0.6]",
                       "experiment.receivers=[iq]", "experiment.search_dbm=[-90.0,-72.0]", "sim.fidelity=beat"],
    "mdp_nep": ["experiment.trials_per_point=8", "experiment.neps_w_rthz=[1.2e-11]", "experiment.receivers=[iq]",
                "experiment.search_dbm=[-95.0,-77.0]", "sim.fidelity=beat"],
    "mdp_lo": ["experiment.trials_per_point=8", "experiment.lo_powers_w=[5.0e-3]", "experiment.receivers=[iq]",
               "experiment.search_dbm=[-100.0,-82.0]", "sim.fidelity=beat"],
    "range_accuracy": ["experiment.trials_per_point=8", "experiment.snrs_db=[5.0,25.0]", "experiment.receivers=[iq]",
                       "experiment.estimators=[candan,zoom]", "sim.fidelity=beat", "sim.max_memory_gb=0.01"],
    "lo_rin": ["experiment.trials_per_point=4", "experiment.lo_powers_w=[1.0e-3,1.0e-1]", "sim.fidelity=beat"],
    "chirp_nonlinearity": ["experiment.receivers=[iq]", "system.pulse_length_s=4e-6", "system.pri_s=1e-5",
                           "scene.gate_m=0.001", "scene.range_m=15.13"],
    "adc": ["experiment.adc_bits=[4,8]", "experiment.adc_loadings=[2.0]", "experiment.trials_per_point=4",
            "system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=15.13",
            "scene.input_power_dbm=-95"],
    "scan": ["experiment.scan_pixels=4", "experiment.footprint_samples=4"],
    "homodyne": ["experiment.trials_per_point=4", "experiment.input_powers_dbm=[-90.0]", "experiment.lo_powers_w=[5.0e-4]",
                 "sim.fidelity=beat"],
    "multimode": ["experiment.receiver_modes=[1,2]", "experiment.snrs_db=[5.0]", "experiment.trials_per_point=8"],
    "fmcw": ["experiment.trials_per_point=4", "experiment.input_powers_dbm=[-95.0]", "system.pulse_length_s=4e-6",
             "system.pri_s=1e-5", "sim.pulses=2", "scene.range_m=15.13"],
    "excess_pulse": ["experiment.trials_per_point=4", "experiment.windows_s=[4e-6,2e-6]", "experiment.ranges_m=[5.0,20.0]",
                     "system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.range_m=20.0"],
}

# A bin-centred target: the beat on bin 173 of the range window (the default scene's is 173.45).
BIN = 173


def bin_centred_range_m(cfg) -> float:
    return cfg.scene.gate_m + BIN * SPEED_OF_LIGHT_M_S / (2 * cfg.system.chirp_bandwidth_hz)


# ------------------------------------------------------------------------------ configs, runs


@pytest.mark.parametrize("name", NAMES)
def test_experiment_config_composes(name):
    cfg = compose([f"experiment={name}"])
    validate(cfg)
    assert cfg.experiment.name == name
    assert cfg.system.name == "thesis_simulation"  # section 5.2/5.3 parameters: resp 1 A/W
    assert cfg.system.responsivity_a_w == 1.0


@pytest.mark.parametrize("name", NAMES)
def test_experiment_runs_tiny(name, tmp_path):
    cfg = compose([f"experiment={name}", "sim.plots=false"] + TINY[name])
    results = run(cfg, tmp_path, echo=lambda *a: None)
    exp = results["experiment"]
    assert exp["name"] == name
    assert (tmp_path / f"{name}.csv").is_file() and exp["csv"] == f"{name}.csv"
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored["complete"] is True and stored["experiment"]["name"] == name
    json.dumps(exp, allow_nan=False)


def test_experiment_writes_its_figure(tmp_path):
    results = run(compose(["experiment=lo_snr"]), tmp_path, echo=lambda *a: None)
    assert results["experiment"]["figure"] == "lo_snr.png" and (tmp_path / "lo_snr.png").is_file()


# ------------------------------------------------------------------------------ noise tables


def test_printed_match_rule():
    m = noise_tables.printed_match
    assert m(-115.1988, "-115.19")  # truncated
    assert m(-114.8455, "-114.84") and m(-114.8455, "-114.85")  # truncated or rounded
    assert m(-95.9176, "-95.90")  # the trailing zero is padding: -95.9
    assert m(-85.9133, "-85.913")
    assert not m(-105.9133, "-105.92")
    assert not m(-123.5, "-123.36")


def test_noise_tables_reproduce_the_thesis_with_thesis_units(tmp_path):
    cfg = compose(["experiment=noise_tables", "experiment.thesis_units=true", "sim.plots=false"])
    exp = run(cfg, tmp_path, echo=lambda *a: None)["experiment"]
    assert exp["convention"] == "thesis" and exp["table"] == exp["tables"]["thesis"]
    printed = noise_tables.thesis_printed()
    bad = set()
    for i, lo in enumerate(exp["lo_powers_dbm"]):
        rows = {float(r[0]): r[1:] for r in printed[round(lo)]}
        for j, p in enumerate(exp["input_powers_dbm"]):
            for col, text in zip(noise_tables.COLUMNS, rows[p]):
                v = exp["table"][i][col][j]
                if not noise_tables.printed_match(v, text):
                    bad.add((lo, p, col))
                # and within one unit of the printed last digit, or two for a padded trailing zero
                decimals = len(text.partition(".")[2])
                unit = 10.0 ** -(decimals - (1 if decimals and text.endswith("0") else 0))
                if (lo, p, col) not in noise_tables.THESIS_TYPOS:
                    assert abs(v - float(text)) <= unit + 1e-9, (lo, p, col, v, text)
    assert bad == set(noise_tables.THESIS_TYPOS)
    assert exp["reproduction"]["entries"] == 280 and exp["reproduction"]["matched"] == 278


def test_noise_tables_physical_by_hand(tmp_path):
    exp = run(compose(["experiment=noise_tables", "sim.plots=false"]), tmp_path, echo=lambda *a: None)["experiment"]
    assert exp["convention"] == "physical"
    resp, nep, b, dark, q = 1.0, 2.4e-11, 800e6, 1e-9, 1.602176634e-19
    dbm = lambda a2: 10 * math.log10(a2 / 1e-3)  # noqa: E731  (A^2 into 1 ohm, re 1 mW)
    for i, lo_dbm in enumerate(exp["lo_powers_dbm"]):
        lo = 10 ** (lo_dbm / 10) / 1e3
        for j, p_dbm in enumerate(exp["input_powers_dbm"]):
            p = 10 ** (p_dbm / 10) / 1e3
            th = resp**2 * nep**2 * b
            sh = 2 * q * (resp * (lo + p) + dark) * b
            want = {"p_n_th": dbm(th), "p_n_sh": dbm(sh), "p_n_total": dbm(th + sh),
                    "p_coh": dbm(2 * resp**2 * lo * p), "p_incoh": dbm(resp**2 * p**2)}
            for col, v in want.items():
                assert exp["table"][i][col][j] == pytest.approx(v, abs=1e-9), (lo_dbm, p_dbm, col)
    assert exp["table"][0]["p_n_th"][0] == pytest.approx(-93.365, abs=1e-3)
    assert exp["findings"]["thermal_equals_shot_lo_dbm"] == pytest.approx(
        10 * math.log10(resp * nep**2 / (2 * q) / 1e-3))


def test_lo_snr_by_hand(tmp_path):
    exp = run(compose(["experiment=lo_snr", "sim.plots=false"]), tmp_path, echo=lambda *a: None)["experiment"]
    resp, nep, b, q, pr = 1.0, 2.4e-11, 800e6, 1.602176634e-19, 1e-12
    for lo, phys, thesis in zip(exp["lo_powers_w"], exp["curves"]["physical"], exp["curves"]["thesis"]):
        want_p = 2 * resp**2 * lo * pr / (resp**2 * nep**2 * b + 2 * q * (resp * (lo + pr) + 1e-9) * b)
        lo_t = lo * 1e3  # the thesis's LO slip
        want_t = resp**2 * lo_t * pr / (resp**2 * nep**2 * b + 2 * 1.6e-19 * resp * (lo_t + pr) * b)
        assert phys == pytest.approx(10 * math.log10(want_p), abs=1e-9)
        assert thesis == pytest.approx(10 * math.log10(want_t), abs=1e-9)
    s = exp["summary"]
    assert s["physical"]["gain_beyond_0dbm_db"] > 4 and s["thesis"]["gain_beyond_0dbm_db"] < 0.01
    assert lo_snr.knee_dbm(compose(["experiment=lo_snr"]).system, "physical") == pytest.approx(2.5468, abs=1e-3)


# ------------------------------------------------------------------------- detection and MDP


def _iq_beat(*extra):
    cfg = compose(["system=thesis_simulation", "receiver=iq", "sim.fidelity=beat", "sim.pulses=1",
                   "sim.plots=false", *extra])
    cfg.scene.range_m = bin_centred_range_m(cfg)
    return cfg


def _bin_snr(cfg, power_w: float) -> float:
    """Tone power at the true bin over the expected noise per bin, from the beat level."""
    sim = Simulator.from_config(cfg, input_power_w=power_w)
    tone = sim.level.tone_bins(sim.scene)[0]
    return float(tone.abs().max() ** 2 / sim.level.expected_noise_per_bin()[0])


def test_stretch_snr_is_the_beat_level_bin_snr():
    cfg = _iq_beat()
    s = cfg.system
    p = 1e-12
    pd_snr = lb.coherent_snr(s.responsivity_a_w, p, s.lo_power_w, s.nep_w_rthz, s.receiver_bandwidth_hz,
                             s.dark_current_a)
    overlap = 1 - 2 * (cfg.scene.range_m - cfg.scene.gate_m) / SPEED_OF_LIGHT_M_S / s.pulse_length_s
    stretch = float(lb.stretch_output_snr(pd_snr, s.receiver_bandwidth_hz, s.pulse_length_s, s.modulation_index))
    assert _bin_snr(cfg, p) == pytest.approx(stretch * overlap**2, rel=2e-3)


def _analytic_mdp_w(cfg, pd_target: float, pfa: float) -> float:
    """The power where Marcum's Q of the linear stretch SNR (times the overlap loss) is pd_target."""
    s = cfg.system
    overlap = 1 - 2 * (cfg.scene.range_m - cfg.scene.gate_m) / SPEED_OF_LIGHT_M_S / s.pulse_length_s

    def pd(p_w):
        pd_snr = lb.coherent_snr(s.responsivity_a_w, p_w, s.lo_power_w, s.nep_w_rthz, s.receiver_bandwidth_hz,
                                 s.dark_current_a)
        snr = lb.stretch_output_snr(pd_snr, s.receiver_bandwidth_hz, s.pulse_length_s, s.modulation_index)
        return float(detection_probability_known_tone(snr * overlap**2, pfa))

    lo, hi = -110.0, -60.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pd(10 ** ((mid - 30) / 10)) < pd_target else (lo, mid)
    return 10 ** ((0.5 * (lo + hi) - 30) / 10)


def test_mdp_search_finds_the_marcum_answer():
    cfg = _iq_beat()
    want_dbm = 10 * math.log10(_analytic_mdp_w(cfg, 0.9, 1e-4)) + 30
    res = mdp.minimum_detectable_power(cfg, want_dbm - 9, want_dbm + 9, trials_per_power=300, pd_target=0.9)
    assert res.power_dbm_low <= want_dbm <= res.power_dbm_high, (res.power_dbm_low, want_dbm, res.power_dbm_high)
    assert abs(res.power_dbm - want_dbm) < 0.5
    assert res.power_dbm_high - res.power_dbm_low < 1.5


def test_monte_carlo_pd_matches_marcum_q():
    cfg = _iq_beat("sim.trials=4000")
    pfa = 1e-4
    p_w = _analytic_mdp_w(cfg, 0.5, pfa)  # a power where Pd ~ 0.5: the most sensitive test
    sim = Simulator.from_config(cfg, input_power_w=p_w)
    y = sim.run(progress=False).spectrum
    _, _, kt = sim.truth()
    noise = float(sim.level.expected_noise_per_bin()[0])
    hits = int(((y.abs() ** 2).gather(-1, kt[:1].expand(len(y)).unsqueeze(-1)).squeeze(-1)
                > -math.log(pfa) * noise).sum())
    lo, hi = wilson_interval(hits, len(y), 0.99)
    s = _bin_snr(cfg, p_w)
    want = float(marcum_q1(math.sqrt(2 * s), math.sqrt(-2 * math.log(pfa))))
    assert 0.4 < want < 0.6
    assert lo <= want <= hi, (hits / len(y), lo, hi, want)
    # the search's rule (torchladar.estimation.detect) agrees with it on a bin-centred target
    det = detect(y, kt[:1], pfa).double().mean().item()
    assert abs(det - want) < 0.05


@pytest.mark.parametrize("fidelity,trials", [("beat", 400), ("baseband", 40)])
def test_false_alarm_rate_of_noise_only_runs(fidelity, trials):
    pfa = 1e-2
    cfg = _iq_beat(f"sim.fidelity={fidelity}", f"sim.trials={trials}")
    y = Simulator.from_config(cfg, input_power_w=0.0).run(progress=False).spectrum
    power = (y.abs() ** 2).to(torch.float64)
    noise = float(power.mean())  # pooled over trials and the range window
    cells = power.numel()
    count = int((power > -math.log(pfa) * noise).sum())
    lo, hi = wilson_interval(count, cells, 0.99)
    assert lo <= pfa <= hi, (count / cells, lo, hi)


def test_isotonic_fit():
    iso = mdp._isotonic
    assert iso([0.1, 0.3, 0.2, 0.5]) == pytest.approx([0.1, 0.25, 0.25, 0.5])
    assert iso([0.0, 0.9, 0.8, 0.7, 1.0]) == pytest.approx([0.0, 0.8, 0.8, 0.8, 1.0])
    assert iso([1.0, 0.0]) == pytest.approx([0.5, 0.5])
    v = [0.0, 0.2, 0.4]
    assert iso(v) == v
    assert iso([]) == []


def _pool_adjacent_violators(values):
    blocks = []  # [mean, count]
    for v in values:
        blocks.append([v, 1])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            (m2, n2), (m1, n1) = blocks.pop(), blocks.pop()
            blocks.append([(m1 * n1 + m2 * n2) / (n1 + n2), n1 + n2])
    return [m for m, n in blocks for _ in range(n)]


def test_isotonic_fit_is_pool_adjacent_violators():
    gen = torch.Generator().manual_seed(5)
    for size in (1, 2, 5, 17, 40):
        v = torch.rand(size, generator=gen, dtype=torch.float64).tolist()
        fit = mdp._isotonic(v)
        assert fit == pytest.approx(_pool_adjacent_violators(v), rel=1e-12, abs=1e-15)
        assert all(x <= y for x, y in zip(fit, fit[1:]))


def test_detection_curve_equals_the_batched_run():
    """Each power as its own scene over its slice of trial indices = one per-trial batched run."""
    cfg = compose(["system=thesis_simulation", "receiver=iq", "sim.fidelity=beat", "sim.pulses=1"])
    powers, n = [-86.0, -83.0], 24
    pd, _, _ = mdp.detection_curve(cfg, powers, n)
    p_w = torch.tensor([10 ** ((p - 30) / 10) for p in powers], dtype=torch.float64).repeat_interleave(n)
    batched = cfg.copy()
    batched.sim.trials = len(p_w)
    sim = Simulator.from_config(batched, input_power_w=p_w)
    _, _, kt = sim.truth()
    hits = detect(sim.run(progress=False).spectrum, kt, cfg.receiver.detection_pfa).reshape(len(powers), n)
    assert pd == [c / n for c in hits.sum(-1).tolist()]


def test_visible_criterion_constants():
    from torchladar.experiments import _mdp_table as mt

    assert mt.TABLE55_SNR_DB == pytest.approx(2.15)
    assert mt.VISIBLE_SNR_DB == pytest.approx(2.15 + 10 * math.log10(0.3795e-12 / 0.5e-12), abs=0.01)
    pfa = mt.visible_pfa()
    assert float(detection_probability_known_tone(10 ** (mt.VISIBLE_SNR_DB / 10), pfa)) == pytest.approx(0.5, abs=1e-6)
    assert ELECTRON_CHARGE_C > 1.6e-19


def test_multirun_runs_the_experiments(tmp_path):
    out = subprocess.run([sys.executable, "-m", "torchladar", "-m", "experiment=noise_tables,lo_snr",
                          f"hydra.sweep.dir={tmp_path}", "sim.plots=false"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    names = sorted(json.loads(p.read_text())["experiment"]["name"] for p in tmp_path.rglob("results.json"))
    assert names == ["lo_snr", "noise_tables"]


def test_an_unreachable_roc_snr_is_a_configuration_error(tmp_path):
    """A bin SNR beyond the system's shot-noise limit has no input power: a ConfigError naming the key."""
    from torchladar.config import ConfigError

    with pytest.raises(ConfigError, match=r"experiment.snrs_db = 300.0 is invalid: .*shot-noise limit"):
        run(compose(["experiment=roc", "experiment.snrs_db=[300.0]", "experiment.trials_per_point=4", "sim.plots=false"]),
            tmp_path, echo=lambda *_: None)


def test_the_roc_matches_marcum_q_and_swerling_within_its_intervals(tmp_path):
    """experiment=roc at two bin SNRs, 20 000 trials each: of the 36 (target, SNR, Pfa) points, at
    most 2 closed forms fall outside the simulated Pd's 99 % Wilson interval (0.4 expected), none
    by more than 0.02, and the simulated false-alarm rate is the design Pfa within 20 % where it
    is counted on 800 or more alarms."""
    from torchladar.app import compose, run

    res = run(compose(["experiment=roc", "experiment.snrs_db=[3.0,10.0]", "sim.plots=false"]), tmp_path,
              echo=lambda *_: None)["experiment"]
    points = res["points"]
    assert len(points) == 36 and {p["target"] for p in points} == {"none", "speckle"}
    assert sum(not p["inside"] for p in points) <= 2
    assert max(abs(p["pd"] - p["pd_theory"]) for p in points) < 0.02
    for p in points:
        if p["pfa_design"] * p["noise_cells"] >= 800:
            assert p["pfa"] == pytest.approx(p["pfa_design"], rel=0.2)
    assert (tmp_path / "roc.csv").is_file()


def test_an_experiment_says_what_it_wrote_and_not_the_scenes_link_budget(tmp_path):
    from torchladar.app import compose, run

    lines: list[str] = []
    run(compose(["experiment=noise_tables"]), tmp_path, echo=lines.append)
    text = "\n".join(lines)
    assert f"noise_tables: wrote {tmp_path / 'noise_tables.csv'}" in text
    assert f"noise_tables: wrote {tmp_path / 'noise_tables.png'}" in text
    assert "link budget (" not in text  # in results.json and the debug log, not the report


# ------------------------------------------------------------------------------ a level without noise

#: the experiments that measure noise statistics (detections, false alarms, output SNR, range errors)
#: from simulated spectra: budget's spectrum is the noise-free expectation, so each refuses it by name
MEASURE_NOISE = ("batch_sweep", "roc", "integration", "mdp_modulation", "mdp_nep", "mdp_lo", "range_accuracy",
                 "homodyne", "lo_rin", "fmcw", "excess_pulse", "multimode", "range_doppler", "scan")


@pytest.mark.parametrize("name", MEASURE_NOISE)
def test_an_experiment_that_measures_noise_refuses_the_budget_level(name):
    from torchladar.config import ConfigError

    with pytest.raises(ConfigError, match=rf"^sim\.fidelity = 'budget' is invalid for experiment={name}: it measures "
                                          r"noise in simulated spectra, and budget draws none .*: use beat, rician, "
                                          r"baseband, if, passband or auto$"):
        run(compose([f"experiment={name}", "sim.fidelity=budget", "sim.plots=false"]), None, echo=lambda *a: None)


def test_adc_refuses_a_level_that_does_not_quantise_through_the_shared_helper():
    from torchladar.config import ConfigError
    from torchladar.experiments import adc

    # adc.run directly (the configuration check, torchladar/validation.py, refuses it first from the command line)
    with pytest.raises(ConfigError, match=r"^sim\.fidelity = 'budget' is invalid for experiment=adc: it needs a level "
                                          r"that quantises its samples: use passband, if or baseband$"):
        adc.run(compose(["experiment=adc", "sim.fidelity=budget"]), None, echo=lambda *a: None)


@pytest.mark.parametrize("name", ["noise_tables", "lo_snr"])
def test_the_closed_form_experiments_still_run_at_budget(name):
    exp = run(compose([f"experiment={name}", "sim.fidelity=budget", "sim.plots=false"]), None,
              echo=lambda *a: None)["experiment"]
    assert exp["name"] == name


def test_auto_never_runs_budget_where_noise_is_measured():
    from torchladar.config import ConfigError
    from torchladar.experiments._common import noisy_simulator

    cfg = _iq_beat("sim.fidelity=auto", "sim.trials=16")
    assert Simulator.from_config(cfg).fidelity == "budget"  # auto's cheapest exact level for the I/Q receiver
    sim = noisy_simulator(cfg)
    assert sim.fidelity == "beat" and sim.fidelity_reason.startswith("beat: exact by construction")
    assert "warning" not in sim.validity
    # far below the MDP a noisy level detects (almost) nothing; budget's noise-free spectrum detected every trial
    pd, _, _ = mdp.detection_curve(cfg, [-150.0], 16)
    assert pd[0] < 0.2
    with pytest.raises(ConfigError, match=r"sim\.fidelity = 'budget' is invalid"):
        mdp.detection_curve(_iq_beat("sim.fidelity=budget"), [-150.0], 16)
