"""The printed report explains the run: where it sits against its receiver's threshold, what
limits it, and what would change that -- each claim checked against the simulator itself."""

from __future__ import annotations

import re

import pytest
import torch

from torchladar.link_budget import LinkBudget
from torchladar.readout import axes
from torchladar.report import ESTIMATION_THRESHOLD_SNR_DB, NOISE_NAMES, RECTIFIER_THRESHOLD_CNR_DB, report_text
from torchladar.simulator import Simulator

TINY = ["sim.trials=2", "sim.pulses=1"]


def run(cfg):
    budget = LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses)
    outcome = Simulator.from_config(cfg, budget=budget).run(progress=False)
    return outcome, outcome.report(budget)


def line(report: str, label: str) -> str:
    (found,) = [ln for ln in report.splitlines() if ln.strip().startswith(label)]
    return found


def test_the_default_scene_is_reported_below_the_envelope_threshold_with_its_limiting_noise(short_cfg):
    outcome, report = run(short_cfg(*TINY))
    r = outcome.results
    assert r["photodiode_cnr_db"] < RECTIFIER_THRESHOLD_CNR_DB[0]
    assert "below the envelope detector's threshold" in line(report, "regime")
    assert f"CNR {r['photodiode_cnr_db']:.1f} dB" in line(report, "regime")
    terms = r["noise_psd_terms_a2_hz"]
    assert sum(terms.values()) == pytest.approx(r["noise_psd_a2_hz"], rel=1e-12)
    top = max(terms, key=terms.get)
    limits = line(report, "limited by")
    assert "the detector's threshold" in limits
    assert limits.split("; ")[1].startswith(f"{NOISE_NAMES[top]} noise")
    assert "would change it" in report and "I/Q receiver" in line(report, "would change it")


def test_the_limiting_noise_follows_the_noise_sources(short_cfg):
    _, report = run(short_cfg(*TINY, "sim.thermal_noise=false"))
    assert line(report, "limited by").split("; ")[1].startswith("LO shot noise (100 %")
    _, report = run(short_cfg(*TINY, "sim.shot_noise=false"))
    assert line(report, "limited by").split("; ")[1].startswith("thermal noise (100 %")


def test_a_strong_iq_scene_is_reported_above_the_range_threshold(short_cfg):
    outcome, report = run(short_cfg(*TINY, "receiver.detector=iq", "scene.input_power_dbm=-60", "sim.fidelity=baseband"))
    assert outcome.results["output_snr_db"] > ESTIMATION_THRESHOLD_SNR_DB[1]
    assert "above the range estimate's threshold" in line(report, "regime")
    assert "threshold" not in line(report, "limited by")
    assert "would change it" not in report


def test_an_undefined_lower_bound_prints_as_less_than(short_cfg):
    outcome, _ = run(short_cfg(*TINY, "sim.fidelity=budget"))
    r = dict(outcome.results, output_snr_db_ci95=[None, -2.0])
    snr = line(report_text(r), "output SNR")
    assert "< -2.00 dB" in snr and " - " not in snr
    r = dict(outcome.results, output_snr_db=None, output_snr_db_ci95=[None, 1.5])
    assert "< 1.50 dB" in line(report_text(r), "output SNR")


def _remedies(report: str) -> dict[str, float]:
    text = line(report, "would change it")
    out = {}
    if m := re.search(r"\+([\d.]+) dB input power", text):
        out["power_db"] = float(m.group(1))
    if m := re.search(r"about (\d+) pulses", text):
        out["pulses"] = int(m.group(1))
    return out


def test_the_iq_remedies_reach_the_range_threshold(short_cfg):
    """The input power and the pulse count the report names bring the I/Q receiver (the budget
    level: its expectation) to the top of the range estimate's threshold, to within what the
    tone's own sidelobes add to the far bins' noise level as it grows (0.1 dB at 15 dB here)."""
    base = ["receiver.detector=iq", "sim.fidelity=budget", "sim.pulses=2", "scene.input_power_dbm=-95"]
    outcome, report = run(short_cfg(*base))
    assert "below the range estimate's threshold" in line(report, "regime")
    fix = _remedies(report)
    target = ESTIMATION_THRESHOLD_SNR_DB[1]
    louder, _ = run(short_cfg(*base, f"scene.input_power_dbm={-95 + fix['power_db']}"))
    assert louder.results["output_snr_db"] == pytest.approx(target, abs=0.25)
    longer, _ = run(short_cfg(*base, f"sim.pulses={fix['pulses']}"))
    assert target - 0.25 <= longer.results["output_snr_db"] < target + 0.3
    assert outcome.results["output_snr_db"] < target - 1


def test_the_envelope_power_remedy_reaches_the_threshold_region(short_cfg):
    _, report = run(short_cfg(*TINY, "sim.fidelity=budget"))
    fix = _remedies(report)
    louder, _ = run(short_cfg(*TINY, "sim.fidelity=budget", f"scene.input_power_dbm={-96.82 + fix['power_db']}"))
    assert louder.results["photodiode_cnr_db"] == pytest.approx(RECTIFIER_THRESHOLD_CNR_DB[0], abs=0.1)


def test_a_range_rmse_the_closed_form_cannot_give_is_said_and_cfar_is_reported(cfg):
    res = dict(Simulator.from_config(cfg("sim.fidelity=budget", "receiver.detector=iq")).run().results)
    res["range_rmse_m"] = None  # what the closed form returns when the estimator's spread cannot be propagated
    assert "range RMSE / bias      n/a (not in closed form)" in report_text(res)
    out = Simulator.from_config(cfg("receiver.detector=iq", "sim.fidelity=beat", "receiver.cfar.method=ca",
                                    "scene.input_power_dbm=-85")).run(progress=False)
    assert "CFAR                   Pd 1.000" in out.report() and "(design 0.0001)" in out.report()


def test_the_closed_forms_range_error_far_below_threshold_is_the_windows_outliers(cfg):
    """Far below threshold a noise bin wins the peak search: the budget level's RMSE is that of a
    bin uniform over the range window (span/sqrt(12) about its middle, span/sqrt(3) from an edge). The
    linearised spread of the trials whose peak is found, 1/sqrt(SNR), is held to the three bins the
    search accepts (it made the RMSE 1.2e12 m at 1e-30 W transmitted)."""
    sim = Simulator.from_config(cfg("sim.fidelity=budget", "receiver.detector=iq", "system.transmit_power_w=1e-30"))
    res = sim.run(progress=False).results
    r = axes(sim.setup)[1]
    span = float(r[-1] - r[0])
    assert 0.2 * span < res["range_rmse_m"] < 0.6 * span, (res["range_rmse_m"], span)
    assert res["range_std_m"] <= 3 * float(r[1] - r[0]) / 12**0.5 * (1 + 1e-12)


@pytest.mark.parametrize("power", [None, -100.0])
def test_the_closed_forms_range_error_at_threshold_is_the_beat_levels(cfg, power):
    """At the I/Q receiver's threshold (the default scene: Pd 0.91; -100 dBm: Pd 0.34) the outliers
    dominate the RMSE. The closed form took the target's power in one cell, where an off-centre beat
    (0.45 bin here) splits it between two that the peak search both accepts: 20.1 m against beat's
    11-12.5 m. Within 3 Monte Carlo errors of beat's 2000 trials (the RMSE's relative error ~
    1/sqrt(2*outliers), the outliers' share from the closed form)."""
    extra = [] if power is None else [f"scene.input_power_dbm={power}"]
    budget = Simulator.from_config(cfg("sim.fidelity=budget", "receiver.detector=iq", *extra)).run(progress=False).results
    beat = Simulator.from_config(cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.trials=2000", "sim.seed=1",
                                     *extra)).run(progress=False).results
    outliers = 2000 * min(1.0, (budget["range_rmse_m"] / 70.0) ** 2)  # an outlier's rms error is ~70 m here
    tolerance = 3 / (2 * outliers) ** 0.5
    assert abs(budget["range_rmse_m"] / beat["range_rmse_m"] - 1) < tolerance, (budget["range_rmse_m"],
                                                                                beat["range_rmse_m"], tolerance)


@pytest.mark.parametrize("power", [-90, -76, -74])
def test_the_envelope_receivers_closed_form_is_the_rician_levels_expectation(cfg, power):
    """The envelope receiver's budget evaluates the rician level's mean and noise profile: far below
    threshold (-90 dBm at 100 m, the noise-only profile) and across it (-76 and -74 dBm: Pd 0.24 and 0.90)
    its output SNR, Pd and RMSE are those of 2000 rician trials within 3 Monte Carlo errors (the linearised
    closed form it replaced was 3-16 dB high below threshold)."""
    base = ["system=thesis_simulation", "scene.range_m=100", "scene.gate_m=0.001", f"scene.input_power_dbm={power}",
            "sim.pulses=1"]
    budget = Simulator.from_config(cfg("sim.fidelity=budget", *base)).run(progress=False).results
    rician = Simulator.from_config(cfg("sim.fidelity=rician", "sim.trials=2000", "sim.seed=1", *base)).run(
        progress=False).results
    assert budget["validity"]["exact"] and "warning" not in budget["validity"]
    lo, hi = rician["output_snr_db_ci95"]
    if lo is not None:  # a measurable signal: its 95 % interval is about 2 sigma each side
        assert abs(budget["output_snr_db"] - rician["output_snr_db"]) < 1.5 * (hi - lo), (budget, rician)
    else:  # none: the closed form is below the interval's top
        assert budget["output_snr_db"] < hi
    pd = budget["detection_probability"]
    assert abs(pd - rician["detection_probability"]) < 3 * max(pd * (1 - pd), 1 / 2000) ** 0.5 / 2000**0.5 + 1e-3
    outliers = 2000 * min(1.0, (budget["range_rmse_m"] / 70.0) ** 2)  # an outlier's rms error is ~70 m here
    assert abs(budget["range_rmse_m"] / rician["range_rmse_m"] - 1) < 3 / (2 * max(outliers, 1)) ** 0.5
    # the mean error: the outliers' mean offset (the window is not centred on the target) included
    assert abs(budget["range_bias_m"] - rician["range_bias_m"]) < 3 * rician["range_rmse_m"] / 2000**0.5 + 0.01


def test_the_closed_forms_range_error_without_noise_is_its_bias(cfg):
    """No receiver noise: every cell's SNR is infinite, so the outlier share must come from the peak
    search on the tone itself (it read every cell as a rival and gave 64 m)."""
    res = Simulator.from_config(cfg("sim.fidelity=budget", "receiver.detector=iq", "sim.thermal_noise=false",
                                    "sim.shot_noise=false")).run(progress=False).results
    assert res["range_rmse_m"] == pytest.approx(abs(res["range_bias_m"]), rel=1e-12)
    assert res["range_rmse_m"] < 0.01


@pytest.mark.parametrize("snr", [3.0, 8.0, 15.0])
def test_the_outlier_probability_is_the_peak_searchs(snr):
    """A tone of signal over noise ``snr`` in one of 100 cells, a sidelobe of a third of it beside it and a
    tenth of it far off: the closed form's outlier probability against 40 000 Monte Carlo peak searches."""
    from torchladar.levels.closed_form import outlier_probability

    s = torch.zeros(1, 100, dtype=torch.float64)
    s[0, 50], s[0, 51], s[0, 80] = snr, snr / 3, snr / 10
    g = torch.Generator().manual_seed(3)
    n = 40000
    y = torch.complex(torch.randn(n, 100, generator=g, dtype=torch.float64),
                      torch.randn(n, 100, generator=g, dtype=torch.float64)) / 2**0.5 + s.sqrt()
    mc = float(((y.abs().argmax(-1) - 50).abs() > 1).double().mean())
    p = float(outlier_probability(s, torch.tensor([50])))
    assert abs(p - mc) < 4 * (max(mc, 1 / n) * (1 - mc) / n) ** 0.5, (p, mc)


def test_the_outlier_probability_of_a_very_strong_return_is_zero():
    """An 88 dB target beside 77 to 86 dB sidelobes (a strong return's exact mean, P_in >> P_LO): the SNRs
    had been clamped at 60 dB, which tied them and gave an outlier probability of 0.73 (budget RMSE 6.5 m,
    passband 0.09 m); the grid now follows the target at any SNR."""
    from torchladar.levels.closed_form import outlier_probability

    s = torch.full((1, 42), 10**7.66, dtype=torch.float64)
    s[0, 15:19] = torch.tensor([10**8.22, 10**8.84, 10**8.60, 10**7.91])
    s[0, 22] = 10**7.78
    assert float(outlier_probability(s, torch.tensor([16]))) < 1e-12
    s[0, 30] = 10**8.90  # a far cell stronger than the target: it wins
    assert float(outlier_probability(s, torch.tensor([16]))) > 1 - 1e-12
