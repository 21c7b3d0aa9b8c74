"""Every figure the package writes can be read without the thesis: each one, rendered from a
tiny run, is non-blank and every visible axes has a title and both axis labels (a twin axes
shares its partner's title and x label).

The figures are caught as they are saved (``Figure.savefig`` wrapped), so a figure that a run
writes but that no test names is checked too.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from matplotlib.figure import Figure

from test_experiments import TINY as TINY_EXPERIMENTS  # tests/ is on the path, as for conftest
from torchladar.app import compose, run

SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990"]
TINY = ["sim.trials=2", "sim.pulses=1"]
QUIET = {"echo": lambda *_: None}


@pytest.fixture
def saved(monkeypatch):
    """The (figure, path) of every Figure.savefig call while the test runs."""
    caught: list[tuple[Figure, Path]] = []
    original = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        caught.append((self, Path(fname)))
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return caught


def _twin_of(ax, axes) -> list:
    return [o for o in axes if o is not ax and o.get_visible() and np.allclose(o.get_position().bounds,
                                                                           ax.get_position().bounds)]


def check_readable(fig: Figure, path: Path) -> None:
    pixels = matplotlib.image.imread(path)[..., :3]
    assert pixels.var() > 1e-3, f"{path.name} is blank"
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert visible, f"{path.name} has no axes"
    for ax in visible:
        if ax.get_label() == "<colorbar>":  # a colour scale: its label says what it measures
            assert ax.get_ylabel() or ax.get_xlabel(), f"{path.name}: a colour bar without a label"
            continue
        twins = _twin_of(ax, visible)
        where = f"{path.name}, axes {ax.get_title() or ax.get_ylabel() or fig.axes.index(ax)}"
        assert ax.get_title() or any(t.get_title() for t in twins), f"{where}: no title"
        assert ax.get_xlabel() or any(t.get_xlabel() for t in twins), f"{where}: no x label"
        assert ax.get_ylabel(), f"{where}: no y label"
        assert ax.has_data() or any(t.has_data() for t in twins), f"{where}: nothing drawn"


def check_all(saved, expected: set[str]) -> None:
    names = {p.name for _, p in saved}
    assert expected <= names, f"missing figures: {expected - names}"
    for fig, path in saved:
        check_readable(fig, path)


@pytest.mark.parametrize("overrides", [
    ["receiver.detector=envelope"],  # passband: every envelope tap
    ["receiver.detector=iq", "sim.fidelity=baseband", "scene.input_power_dbm=-70"],  # the iq tap, a strong tone
    ["sim.fidelity=budget"],  # the closed-form level: no taps
], ids=["passband-envelope", "baseband-iq", "budget"])
def test_a_runs_figures_are_readable(saved, tmp_path, overrides):
    run(compose(SHORT + TINY + overrides), tmp_path, **QUIET)
    expected = {"range_spectrum.png"} | (set() if "sim.fidelity=budget" in overrides else {"taps.png"})
    check_all(saved, expected)


def test_the_range_spectrum_marks_threshold_estimate_and_truth(saved, tmp_path):
    results = run(compose(SHORT + TINY + ["sim.keep_spectra=true"]), tmp_path, **QUIET)["simulation"]
    (fig,) = [f for f, p in saved if p.name == "range_spectrum.png"]
    (ax,) = fig.axes
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(lb.startswith("detection threshold") for lb in labels)
    assert "true range" in labels and any(lb.startswith("mean estimate") for lb in labels)
    assert "each trial's estimate" in labels
    assert "noise level" in ax.get_ylabel()
    thr = [ln for ln in ax.get_lines() if ln.get_label().startswith("detection threshold")][0]
    assert thr.get_ydata()[0] == pytest.approx(10 * np.log10(results["detection_threshold"]))


def test_tap_panels_are_clipped_named_and_the_range_panel_is_in_metres(saved, tmp_path):
    from torchladar.plots import DYNAMIC_RANGE_DB, TAPS

    run(compose(SHORT + TINY), tmp_path, **QUIET)
    (fig,) = [f for f, p in saved if p.name == "taps.png"]
    panels = [ax for ax in fig.axes if ax.get_visible()]
    for ax in panels:
        (line,) = ax.get_lines()
        assert line.get_ydata().min() >= -DYNAMIC_RANGE_DB and line.get_ydata().max() == pytest.approx(0)
        assert "re peak" in ax.get_ylabel()
        assert any(f"[{thesis}]" in ax.get_title() and ax.get_title().startswith(words)
                   for words, thesis in TAPS.values())
    assert panels[-1].get_xlabel() == "range [m]"
    assert all(ax.get_xlabel().endswith("[MHz]") for ax in panels[:-1])


def test_sweep_figures_are_readable(saved, tmp_path):
    pytest.importorskip("pandas")
    from torchladar import collect as tc

    sweep = tmp_path / "sweep"
    out = subprocess.run([sys.executable, "-m", "torchladar", "-m", *SHORT, *TINY, "sim.plots=false",
                          "sim.fidelity=budget", "system.lo_power_w=5e-5,5e-3", f"hydra.sweep.dir={sweep}"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert tc.main([str(sweep), "--out", str(tmp_path / "collected")]) == 0
    check_all(saved, {"sweep_system.lo_power_w.png"})
    (fig,) = [f for f, p in saved if p.name == "sweep_system.lo_power_w.png"]
    assert str(sweep) not in fig.get_suptitle() and "system.lo_power_w" in fig.get_suptitle()
    axes = {ax.get_ylabel(): ax for ax in fig.axes if ax.get_visible()}
    assert axes["detection probability"].get_ylim() == pytest.approx((-0.03, 1.03))
    assert all(ax.get_xscale() == "log" for ax in axes.values())  # two values a decade apart or more
    fig.canvas.draw()
    for ax in axes.values():
        for tick in ax.get_xticklabels(which="both") + ax.get_yticklabels(which="both"):
            assert "times" not in tick.get_text() and "$" not in tick.get_text() and "^" not in tick.get_text()


@pytest.mark.parametrize("values, log", [
    ([5e-5, 5e-4, 5e-3], True), ([2.4e-12, 2.4e-11], True), ([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11], False),
    ([-95, -90, -85], False), ([1, 3], False), ([1, 10, 100, 1000], True), ([0, 1, 10], False),
])
def test_log_spaced_values_get_a_log_axis(values, log):
    from torchladar.collect import log_spaced

    assert log_spaced(values) is log


#: each experiment at a tiny size (tests/test_experiments.py's, and the impairment sweeps cut short)
EXPERIMENTS = {
    **TINY_EXPERIMENTS,
    "batch_sweep": ["experiment.trials_per_point=2", "sim.fidelity=beat"],
    "impairment_doppler": ["experiment.velocities_m_s=[0.0,1.0e-3]"],
    "impairment_phase_noise": ["experiment.ranges_m=[100.0]", "experiment.trials_per_point=4"],
    "impairment_speckle": ["experiment.snrs_db=[10.0]", "experiment.trials_per_point=20"],
    "impairment_turbulence": ["experiment.d_over_r0=[0.0,1.0]", "experiment.trials_per_point=4"],
    "roc": ["experiment.snrs_db=[8.0]", "experiment.trials_per_point=200"],
    "range_doppler": ["experiment.velocities_m_s=[0.001]", "experiment.trials_per_point=2", "sim.pulses=16"],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_experiment_figures_are_readable(saved, tmp_path, name):
    run(compose([f"experiment={name}"] + EXPERIMENTS[name]), tmp_path, **QUIET)
    assert saved, f"experiment={name} wrote no figure"
    check_all(saved, set())


def test_every_experiment_config_has_a_figure_check():
    from torchladar.app import CONF_DIR

    names = {p.stem for p in (Path(CONF_DIR) / "experiment").glob("*.yaml")} - {"none"}
    assert names == set(EXPERIMENTS)


@pytest.mark.parametrize("n", [10, 3999, 4001, 200_001])
def test_min_max_columns_keeps_every_columns_extremes(n):
    import torch

    from torchladar.plots import min_max_columns

    x = torch.linspace(0.0, 1.0, n, dtype=torch.float64)
    y = torch.randn(n, generator=torch.Generator().manual_seed(n), dtype=torch.float64)
    xs, ys = min_max_columns(x, y, columns=2000)
    if n <= 4000:
        assert torch.equal(xs, x) and torch.equal(ys, y)
        return
    assert len(ys) <= 4000 and torch.all(xs[1:] >= xs[:-1])
    assert float(ys.max()) == float(y.max()) and float(ys.min()) == float(y.min())
    per = -(-n // 2000)
    for c in (0, 7, len(ys) // 2 - 1):  # a column's pair is that run's minimum and maximum
        run = y[c * per:(c + 1) * per]
        assert (float(ys[2 * c]), float(ys[2 * c + 1])) == (float(run.min()), float(run.max()))
        assert float(x[c * per]) <= float(xs[2 * c]) <= float(x[min(n, (c + 1) * per) - 1])
