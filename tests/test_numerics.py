"""Known numerical hazards of the chain, each with the failure it would cause and the fix."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.signal import Signal
from torchladar.simulator import Simulator
from torchladar.stages import CoherentIntegration, MeanRemoval
from torchladar.waveform import chirp, chirp_phase_cycles, phasor


def test_chirp_phase_in_float64_cycles_survives_a_millisecond_pulse():
    """1 ms pulse, 100-360 MHz: ~2.3e5 cycles. A float32 phase (t and the phase in float32)
    is off by a large fraction of a cycle; the float64 wrapped cycles are exact to ~1e-9 cycle,
    and the float32 chirp built from them to the float32 rounding of the cosine (~1e-8 cycle)."""
    T, f0, B = 1e-3, 100e6, 260e6
    k = B / T
    t64 = torch.linspace(0, T, 200_001, dtype=torch.float64)
    exact = torch.remainder(f0 * t64 + 0.5 * k * t64 * t64, 1.0)  # float64 reference (1e-11 cycle here)
    t32 = t64.float()
    naive = torch.remainder(f0 * t32 + 0.5 * k * t32 * t32, 1.0).double()
    err = lambda a: ((a - exact + 0.5) % 1.0 - 0.5).abs().max().item()  # noqa: E731  wrapped difference
    assert err(naive) > 0.01  # measured ~0.03 cycle: visible phase error
    ours = chirp_phase_cycles(t64, f0, k)
    assert err(ours) < 1e-6
    m32 = chirp(t64, f0, k, T, dtype=torch.float32).double()
    m64 = torch.cos(2 * math.pi * exact)
    assert float((m32 - m64).abs().max()) < 1e-6  # i.e. < 1e-6/(2*pi) cycle of phase


def test_lo_dc_dwarfing_the_cross_term_by_1e15_in_float32(short_cfg):
    """P_LO = 100 mW, P_in = -130 dBm: the square law's DC is 1e15 times the IF term in power.
    A float32 square law rounds the IF term away (relative rounding 6e-8 of 70 mA = 4e-9 A vs an
    IF amplitude of 2e-9 A); torchladar forms it in float64 and casts after BPF1 removes the DC."""
    base = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1",
            "system.lo_power_w=0.1", "receiver.detector=iq"]
    p = 1e-16
    y32 = Simulator.from_config(short_cfg(*base), input_power_w=p).run().spectrum
    y64 = Simulator.from_config(short_cfg(*base, "sim.dtype=float64"), input_power_w=p).run().spectrum
    assert float((y32 - y64).abs().max() / y64.abs().max()) < 1e-5
    # the naive way: square law of the fields in float32
    s = short_cfg(*base).system
    sim = Simulator.from_config(short_cfg(*base, "sim.dtype=float64"), input_power_w=p)
    za, _ = sim.level.photocurrent(sim.scene)
    naive = Signal.from_samples(za.float(), sim.level.sample_rate_hz)
    ideal = Signal.from_samples(za, sim.level.sample_rate_hz)
    band = sim.level.receiver.front_end
    err = (band(naive).spectrum().to(torch.complex128) - band(ideal).spectrum()).abs().max()
    assert float(err / band(ideal).spectrum().abs().max()) > 0.1  # the cross term is lost
    assert s.lo_power_w == 0.1


def test_mean_removal_by_the_dc_bin_has_no_cancellation():
    """A float32 signal whose mean is 1e4 times its modulation: zeroing the DC bin keeps the
    modulation to float32 precision of the modulation itself, not of the mean."""
    n = 4096
    t = torch.arange(n, dtype=torch.float64) / n
    x64 = 1e4 + torch.cos(2 * math.pi * 37 * t)
    y = MeanRemoval()(Signal.from_samples(x64.float(), 1.0)).samples().double()
    ref = x64 - x64.mean()
    assert float((y - ref).abs().max()) < 2e-3  # float32 of 1e4 is exact to 1e-3: the input's own rounding


def test_float32_coherent_integration_of_10k_pulses():
    """torch's reductions accumulate pairwise: the float32 mean of 1e4 pulses matches float64 to
    ~1e-6 relative (a naive running sum would drift as ~N*eps = 1e-3)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 10_000, 64, 2, generator=g, dtype=torch.float64) + 3.0
    z64 = torch.view_as_complex(x)
    got = CoherentIntegration()(z64.to(torch.complex64)).to(torch.complex128)
    ref = z64.mean(-2)
    assert float(((got - ref).abs() / ref.abs()).max()) < 1e-5


def test_db_of_zero_and_negative_is_never_an_exception():
    from torchladar.units import ratio_to_db, watts_to_dbm

    assert watts_to_dbm(0.0) == -math.inf and math.isnan(ratio_to_db(-1.0))
    assert torch.isneginf(watts_to_dbm(torch.tensor(0.0)))


def test_brickwall_masks_do_not_leak_a_huge_dc_into_the_band():
    """A 0.7 mA DC beside a 1e-9 A tone in float64: after BPF1 nothing of the DC remains (the
    mask is exactly 0 at DC); what is left is the float64 rounding of the sum itself
    (eps*0.7 mA = 1.6e-19 A), 1e-10 of the tone."""
    from torchladar.filters import MaskFilter

    n, fs = 40_000, 10e9
    t = torch.arange(n, dtype=torch.float64) / fs
    tone = 1e-9 * torch.cos(2 * math.pi * 600e6 * t)
    y = MaskFilter(160e6, 1.06e9)(7e-4 + tone, fs)
    assert float((y - tone).abs().max()) < 1e-18


def test_the_vectorised_phasor_is_polar_to_an_ulp():
    """waveform.phasor (cos + j*sin, vectorised) against torch.polar (scalar sincos), float64."""
    phi = torch.rand(100_000, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 2 * math.pi
    amplitude = torch.rand(100_000, dtype=torch.float64, generator=torch.Generator().manual_seed(2)) * 1e-6
    assert (phasor(phi) - torch.polar(torch.ones_like(phi), phi)).abs().max() <= 2.3e-16  # one ulp of 1
    assert ((phasor(phi, amplitude) - torch.polar(amplitude, phi)).abs() <= 2.3e-16 * amplitude).all()
