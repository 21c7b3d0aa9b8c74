"""The rician level (torchladar/levels/rician.py): its closed forms against scipy, its exact mean
against the baseband chain without noise, its noise against the baseband chain's, what it refuses."""

from __future__ import annotations

import math

import pytest
import torch
from scipy import special, stats  # a runtime dependency: the reference for the closed forms

from torchladar.config import ConfigError
from torchladar.levels.rician import NOISE_ONLY_BELOW_CNR_DB
from torchladar.levels import rician_statistics
from torchladar.levels.rician_statistics import SERIES_BELOW_U, laguerre_half, rayleigh_correlation, rician_mean
from torchladar.simulator import Simulator


def test_the_rician_mean_is_scipys():
    sigma = 0.7  # E|n|**2 = sigma**2: each quadrature has sigma/sqrt(2)
    s = torch.tensor([0.0, 0.1, 0.5, 1.0, 3.0, 6.0], dtype=torch.float64)
    ours = rician_mean(s, torch.tensor(sigma, dtype=torch.float64))
    ref = [stats.rice(b=float(v) / (sigma / math.sqrt(2)), scale=sigma / math.sqrt(2)).mean() for v in s]
    assert torch.allclose(ours, torch.tensor(ref, dtype=torch.float64), rtol=1e-10)
    big = torch.tensor([50.0, 1e4], dtype=torch.float64)  # far above threshold: |s| + sigma**2/(4|s|)
    assert torch.allclose(rician_mean(big, torch.tensor(sigma, dtype=torch.float64)), big + sigma**2 / (4 * big),
                          rtol=1e-8)


def test_the_laguerre_function_is_scipys_on_both_sides_of_its_series():
    u = torch.cat([torch.linspace(0.0, 2 * SERIES_BELOW_U, 4001, dtype=torch.float64),
                   torch.logspace(-12, 3, 301, dtype=torch.float64)])
    ref = torch.tensor(special.hyp1f1(-0.5, 1.0, -u.numpy()), dtype=torch.float64)
    assert torch.allclose(laguerre_half(u), ref, rtol=4e-15, atol=0)  # a few ulps: the series and the Bessel form
    below = u < SERIES_BELOW_U
    bessel = (1 + u) * torch.special.i0e(u / 2) + u * torch.special.i1e(u / 2)  # what the series replaces
    assert torch.allclose(laguerre_half(u)[below], bessel[below], rtol=4e-15, atol=0)


def test_the_rayleigh_correlation_is_the_hypergeometric_function():
    # the series below 1e-4, the AGM (stopped once converged) above, 4/pi at 1; and 2000 random z
    edges = [0.0, 1e-6, 9.9999e-5, 1e-4, 0.1, 0.5, 0.9, 0.999, 1 - 1e-9, 1 - 1e-13, 1.0]
    z = torch.cat([torch.tensor(edges, dtype=torch.float64),
                   torch.rand(2000, dtype=torch.float64, generator=torch.Generator().manual_seed(0))])
    ref = torch.tensor(special.hyp2f1(-0.5, -0.5, 1.0, z.numpy()), dtype=torch.float64)
    assert torch.allclose(rayleigh_correlation(z), ref, rtol=5e-15, atol=0)


@pytest.mark.parametrize("s1, s2", [(1.2, 1.2), (1.2, 0.7 * complex(math.cos(0.5), math.sin(0.5))), (0.3, 2.5j)])
def test_the_mehler_expansion_is_the_envelopes_covariance(monkeypatch, s1, s2):
    """``Cov(|s1 + n1|, |s2 + n2|)`` for two circular complex Gaussians of unit variance and
    correlation ``rho``, by the expansion (:mod:`torchladar.levels.rician_statistics`, orders to 12)
    against 10**6 Monte Carlo pairs: within 4 standard errors. Equal and unequal means, phases, and
    one weak beside one strong."""
    monkeypatch.setattr(rician_statistics, "ORDER", 12)
    rho = 0.5 * complex(math.cos(0.8), math.sin(0.8))
    u = torch.tensor([s1, s2], dtype=torch.complex128)
    x = u.real.square() + u.imag.square()
    betas = rician_statistics.beta_terms(u, x, rician_statistics.phi_at(x, *rician_statistics.phi_table(float(x.max()), 12)))
    series = 0.0
    for (p, q), b in betas.items():
        term = rho**p * rho.conjugate() ** q / (math.factorial(p) * math.factorial(q)) * complex(b[0] * b[1].conj())
        series += (term + (term.conjugate() if p != q else 0)).real  # (q, p): the conjugate term
    series *= math.pi / 4  # c**2 = sigma**2*pi/4
    g = torch.Generator().manual_seed(7)
    n1 = torch.randn(10**6, dtype=torch.complex128, generator=g)
    n2 = rho.conjugate() * n1 + math.sqrt(1 - abs(rho) ** 2) * torch.randn(10**6, dtype=torch.complex128, generator=g)
    a, b = (s1 + n1).abs(), (s2 + n2).abs()
    cov = float(((a - a.mean()) * (b - b.mean())).mean())
    se = float(((a - a.mean()) * (b - b.mean())).std()) / 1e3
    assert abs(series - cov) < 4 * se


def test_without_noise_the_mean_is_the_baseband_chain(short_cfg):
    quiet = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64"]
    bb = Simulator.from_config(short_cfg(*quiet, "sim.fidelity=baseband"), input_power_w=1e-9).run().spectrum
    ri = Simulator.from_config(short_cfg(*quiet, "sim.fidelity=rician"), input_power_w=1e-9).run().spectrum
    assert float((ri - bb).abs().max() / bb.abs().max()) < 1e-10


@pytest.mark.parametrize("power_dbm", [-95, -78])  # the noise-only closed form, and the one with signal x noise
def test_the_noise_and_the_signal_match_the_baseband_chain(short_cfg, power_dbm):
    """400 baseband trials against the rician level's expectations: the far-bin noise level and
    the target bin's power, each within 3 standard errors (about 2 % and 3-5 %)."""
    base = [f"scene.input_power_dbm={power_dbm}", "sim.pulses=1"]
    sim = Simulator.from_config(short_cfg(*base, "sim.fidelity=rician", "sim.trials=2"))
    assert sim.level.noise_only == (sim.level.cnr_db <= NOISE_ONLY_BELOW_CNR_DB)
    ref = Simulator.from_config(short_cfg(*base, "sim.fidelity=baseband", "sim.trials=400")).run()
    fast = Simulator.from_config(short_cfg(*base, "sim.fidelity=rician", "sim.trials=4000")).run()
    _, _, kt = sim.truth()
    for out in (ref, fast):
        out.power = out.spectrum.abs().double() ** 2
    n_ref, n_fast = ref.results["noise_power"], fast.results["noise_power"]
    far_bins = 42 - 17
    assert abs(n_fast / n_ref - 1) < 3 * math.sqrt(1 / (400 * far_bins) + 1 / (4000 * far_bins)) * 1.5
    s_ref, s_fast = ref.power[:, kt[0]], fast.power[:, kt[0]]
    se = math.hypot(float(s_ref.std()) / math.sqrt(400), float(s_fast.std()) / math.sqrt(4000))
    assert abs(float(s_fast.mean() - s_ref.mean())) < 3 * se


@pytest.mark.parametrize("power_dbm, controlled", [(-80, True), (-68, False)])
def test_the_pilot_gives_the_draws_the_chains_noise_per_bin(short_cfg, power_dbm, controlled):
    """The noise per range bin the rician level draws with a pilot (``sim.pilot_pulses``: its
    profile, ``mean(q)/n_beat``) against the baseband chain's own, measured over 2000 pulses (the
    window bins minus the exact mean), for a 4 us pulse: within 3 standard errors (the two Monte Carlo errors, 0.5 % together;
    the closed form the control variate leans on is 0.6 % high there). Without the pilot's
    ``n_beat/(2K)`` scale the draws were K/(K + 1) = 0.977 of the chain's."""
    base = [f"scene.input_power_dbm={power_dbm}", "sim.pulses=1", "sim.pilot_pulses=2000"]
    sim = Simulator.from_config(short_cfg(*base, "sim.fidelity=rician", "sim.trials=2"))
    level = sim.level
    assert level.controlled == controlled and level.measured and not level.noise_only
    with torch.no_grad():
        drawn = float(level.expected_noise_per_bin())
        mean = level._mean_bins(level.setup.scene).reshape(-1)
    chain = Simulator.from_config(short_cfg(*base, "sim.fidelity=baseband", "sim.trials=2000", "sim.dtype=float64"))
    measured = float((chain.run().spectrum.to(torch.complex128) - mean).abs().square().mean())
    K = len(level.setup.window_bins)
    sigma = math.hypot(1 / math.sqrt(2000 * K), 10 ** (level.pilot_error_db / 10) - 1)
    assert abs(drawn / measured - 1) < 3 * sigma + (0.006 if controlled else 0.0)


@pytest.mark.parametrize("power_dbm", [-80, -68, -56])
def test_the_closed_form_gives_the_draws_the_chains_noise_per_bin(short_cfg, power_dbm):
    """The default noise profile (the closed form with the signal x noise products, no pilot)
    against the baseband chain's noise per range bin over 2000 pulses of 4 us, at photodiode CNR
    -16, -4 and +8 dB, where the signal x noise products add 3 % to 120 % to the noise: within 3
    standard errors of the chain's estimate plus 1.2 %, the closed form's largest excess over a long
    pilot at this pulse length (0.8 %) and that pilot's standard error (0.4 %; python -m
    benchmarks.rician). Measured here: +0.6 %, +0.8 %, +0.6 %. The noise-only profile is 3 % to
    54 % short of the chain there, so the check tells the signal x noise products' share from none."""
    base = [f"scene.input_power_dbm={power_dbm}", "sim.pulses=1"]
    level = Simulator.from_config(short_cfg(*base, "sim.fidelity=rician", "sim.trials=2")).level
    assert not level.noise_only and not level.measured
    with torch.no_grad():
        drawn = float(level.expected_noise_per_bin())
        noise_only = float(level.windowed_mean(level.closed_form_profile()) / level.n_beat)
        mean = level._mean_bins(level.setup.scene).reshape(-1)
    chain = Simulator.from_config(short_cfg(*base, "sim.fidelity=baseband", "sim.trials=2000", "sim.dtype=float64"))
    measured = float((chain.run().spectrum.to(torch.complex128) - mean).abs().square().mean())
    sigma = 1 / math.sqrt(2000 * len(level.setup.window_bins))
    assert abs(drawn / measured - 1) < 3 * sigma + 0.012
    assert noise_only / measured < 1 - 0.02
    assert level.validity()["noise_profile"] == "closed form, signal x noise"


def test_rician_refuses_what_it_does_not_model(short_cfg):
    for override, key in (("receiver.detector=iq", "receiver.detector"), ("impairments.target=speckle", "target"),
                          ("impairments.laser_linewidth_hz=5e3", "phase noise"),
                          ("receiver.integration=noncoherent", "non-coherent")):
        extra = ["receiver.estimator=parabolic"] if "noncoherent" in override else []
        with pytest.raises(ConfigError, match=key):
            Simulator.from_config(short_cfg("sim.fidelity=rician", override, *extra))


def test_auto_runs_rician_on_the_thesis_scene_and_says_so(cfg):
    sim = Simulator.from_config(cfg("sim.fidelity=auto", "sim.trials=4", "sim.pulses=2"))
    assert sim.fidelity == "rician" and "exact by construction" in sim.fidelity_reason
    out = sim.run()
    assert out.results["validity"]["exact"] and out.results["validity"]["noise_profile"] == "closed form"


@pytest.mark.slow
@pytest.mark.parametrize("power_dbm", [-84, -72, -63])
def test_rician_against_passband_off_the_calibration_grid(cfg, power_dbm):
    """The section-5.3 system at 100 m (not the grid the levels were measured on): output SNR
    within max(0.3 dB, 2 sigma) of passband's and Pd within 2 sigma (python -m benchmarks.rician
    runs the whole grid)."""
    near = ["system=thesis_simulation", "scene.range_m=100", "scene.gate_m=0.001", f"scene.input_power_dbm={power_dbm}",
            "sim.pulses=1"]
    ref = Simulator.from_config(cfg(*near, "sim.trials=128", "sim.seed=1")).run().results
    fast = Simulator.from_config(cfg(*near, "sim.fidelity=rician", "sim.trials=2048", "sim.seed=2")).run().results
    if all(r["output_snr_db"] is not None and None not in r["output_snr_db_ci95"] for r in (ref, fast)):
        se = math.hypot(*((r["output_snr_db_ci95"][1] - r["output_snr_db_ci95"][0]) / 3.92 for r in (ref, fast)))
        assert abs(fast["output_snr_db"] - ref["output_snr_db"]) <= max(0.3, 2 * se)
    else:  # an interval reaching S <= N: the linear SNR, of standard error about (1 + SNR)/sqrt(trials)
        se = math.hypot(*((1 + abs(r["output_snr"])) / math.sqrt(n) for r, n in ((ref, 128), (fast, 2048))))
        assert abs(fast["output_snr"] - ref["output_snr"]) <= 2 * se
    pd_se = math.hypot(*(math.sqrt(max(r["detection_probability"] * (1 - r["detection_probability"]), 1 / n) / n)
                         for r, n in ((ref, 128), (fast, 2048))))
    assert abs(fast["detection_probability"] - ref["detection_probability"]) <= 2 * pd_se + 1e-9
