"""torchladar.data (on-the-fly datasets, workers, fixed test sets) and the worked example."""

from __future__ import annotations

import importlib.util
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from torchladar.data import (
    DataConfig, RangeDataset, SavedRangeDataset, as_channels, batch_seeds, beat_window_m, data_config,
    output_snr_for_power, power_for_output_snr, write_dataset,
)

SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990", "sim.plots=false"]
BEAT = SHORT + ["sim.fidelity=beat", "receiver.detector=iq", "sim.pulses=1", "sim.device=cpu"]
ROOT = Path(__file__).resolve().parent.parent


pytestmark = pytest.mark.usefixtures("one_thread")  # conftest.py


def dataset(*extra: str) -> RangeDataset:
    return RangeDataset.from_overrides(BEAT + ["data.batch_size=4", "data.batches_per_epoch=5"] + list(extra))


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_batches_are_reproducible_and_seeded_per_epoch():
    ds1, ds2 = dataset(), dataset()
    assert same(ds1.batch(3, epoch=1), ds2.batch(3, epoch=1))  # two datasets, same seed: same batch
    a = ds1.batch(3, epoch=0)
    assert not torch.equal(a["range_m"], ds1.batch(3, epoch=1)["range_m"])  # another epoch
    assert not torch.equal(a["x"], ds1.batch(4, epoch=0)["x"])  # another batch
    assert not torch.equal(a["x"], dataset("data.seed=1").batch(3)["x"])  # another seed
    _, s1 = batch_seeds(0, 0, 3)
    _, s2 = batch_seeds(0, 1, 3)
    assert s1 != s2 and 0 <= s1 < 2**63


def test_negative_epochs_and_batches_and_an_empty_saved_set_are_refused(tmp_path):
    ds = dataset()
    for call in (lambda: ds.set_epoch(-1), lambda: ds.batch(-1), lambda: ds.batch(0, epoch=-2),
                 lambda: write_dataset(tmp_path / "none.pt", ds, batches=0)):
        with pytest.raises(ValueError, match="is invalid"):
            call()


def test_a_data_config_built_in_python_takes_integers_only():
    for key, value in (("batch_size", 4.0), ("batches_per_epoch", True), ("targets", 1.5), ("seed", "3")):
        with pytest.raises(ValueError, match=f"data.{key} = .* must be an integer"):
            DataConfig(**{key: value}).check()
    DataConfig(batch_size=np.int64(4)).check()  # a NumPy integer is one


def test_batch_contents_and_targets():
    ds = dataset("data.input_format=channels", "data.spectrum=true", "data.low=10", "data.high=20")
    b = ds.batch(0)
    B = 4
    assert b["x"].shape == (B, 2, 86) and b["x"].dtype == torch.float32
    assert b["spectrum"].shape == (B, 42) and b["spectrum"].is_complex()
    lo, hi = beat_window_m(ds.cfg, 2.0)
    assert torch.all((b["range_m"] >= lo) & (b["range_m"] <= hi))
    assert torch.all((b["output_snr_db"] >= 10 - 1e-9) & (b["output_snr_db"] <= 20 + 1e-9))
    assert torch.all(b["present"]) and b["detected"].dtype == torch.bool
    assert torch.equal(b["index"], torch.arange(4))
    assert torch.all((b["beat_bin"] >= 1) & (b["beat_bin"] <= 41))
    assert float((b["estimate_m"] - b["range_m"]).abs().max()) < 0.6  # 10-20 dB: the FFT peak is right
    # the beat 'mult' samples and the spectrum carry the same bins
    x = torch.complex(b["x"][:, 0], b["x"][:, 1]).to(torch.complex128)
    atol = 1e-6 * float(b["spectrum"].abs().max())
    assert torch.allclose(torch.fft.fft(x)[:, 1:43] / 86, b["spectrum"].to(torch.complex128), atol=atol)


def test_taps_and_levels():
    assert dataset("data.input=presum_fft").batch(0)["x"].shape == (4, 1, 42)
    assert dataset("data.input=spectrum", "data.input_format=magnitude").batch(0)["x"].shape == (4, 42)
    bb = RangeDataset.from_overrides(SHORT + ["sim.fidelity=baseband", "receiver.detector=envelope", "sim.pulses=2",
                                              "sim.device=cpu", "data.batch_size=2", "data.input=rect_z3gbp"]).batch(0)
    assert bb["x"].shape == (2, 2, 5000) and not bb["x"].is_complex()
    with pytest.raises(Exception, match="sim.taps"):
        dataset("data.input=z3g_filt")
    with pytest.raises(Exception, match="data.strength"):
        data_config(["data.strength=loudness"])
    with pytest.raises(Exception):
        data_config(["data.batch_sise=3"])  # typed: a misspelt key is an error


def test_power_strength_and_absent_targets():
    b = dataset("data.strength=input_power_dbm", "data.low=-100", "data.high=-90", "data.present_probability=0.5",
                "data.batch_size=64").batch(0)
    p_dbm = 10 * torch.log10(b["input_power_w"][b["present"]] / 1e-3)
    assert torch.all((p_dbm >= -100 - 1e-9) & (p_dbm <= -90 + 1e-9))
    assert 10 < int(b["present"].sum()) < 54
    assert torch.all(b["input_power_w"][~b["present"]] == 0)
    assert torch.all(torch.isinf(b["output_snr_db"][~b["present"]]))


def test_snr_mapping_inverts_the_stretch_formula(short_cfg):
    cfg = short_cfg("receiver.detector=iq", "sim.pulses=4")
    snr = torch.tensor([0.3, 1.0, 100.0, 1e4], dtype=torch.float64)
    p = power_for_output_snr(cfg, snr)
    assert torch.allclose(output_snr_for_power(cfg, p), snr, rtol=1e-12)
    from test_chain import power_for_snr_w  # the chain tests' own mapping (thermal + LO shot noise)

    assert float(power_for_output_snr(cfg, 100.0)) == pytest.approx(power_for_snr_w(cfg, 20.0) / 4, rel=1e-6)


@pytest.mark.slow
def test_snr_label_matches_the_measured_output_snr(short_cfg):
    """A bin-centred target at the 20 dB label measures 19.8 dB at the beat level (the tone starts
    at the delay offset: 1.6 % of a 4 us pulse is missing, -0.14 dB, and H(-f_r) ripples)."""
    from tools.targets_numbers import on_bin_range_m

    from torchladar.simulator import Simulator

    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.pulses=1", "sim.trials=2000", "sim.device=cpu")
    p = float(power_for_output_snr(cfg, 100.0))
    out = Simulator.from_config(cfg, range_m=on_bin_range_m(cfg, 17.0), input_power_w=p).run()
    assert out.results["output_snr_db"] == pytest.approx(20.0, abs=0.4)


def collect(loader) -> list[dict]:
    return [b for b in loader]


def test_dataloader_workers_give_the_same_batches_in_the_same_order():
    ds = dataset()  # 5 batches: not a multiple of the worker count
    ref = collect(DataLoader(ds, batch_size=None, num_workers=0))
    two = collect(DataLoader(ds, batch_size=None, num_workers=2))
    assert len(ref) == len(two) == 5
    assert all(same(a, b) for a, b in zip(ref, two))
    idx = torch.cat([b["index"] for b in two]).tolist()
    assert sorted(idx) == list(range(20)) and len(set(idx)) == 20  # none duplicated, none missing
    xs = Counter(tuple(x.flatten().tolist()) for b in two for x in b["x"])
    assert max(xs.values()) == 1  # no duplicated samples either
    ds.set_epoch(1)
    other = collect(DataLoader(ds, batch_size=None, num_workers=2))
    assert not torch.equal(other[0]["x"], ref[0]["x"])
    assert same(other[2], ds.batch(2, epoch=1))


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_persistent_workers_see_each_epoch(context):
    """A persistent worker keeps its copy of the dataset between epochs: the epoch lives in shared
    memory (torchladar.epochs), so set_epoch reaches it (it repeated epoch 0 before)."""
    ds = dataset("data.batches_per_epoch=2")
    loader = DataLoader(ds, batch_size=None, num_workers=2, persistent_workers=True, multiprocessing_context=context)
    for epoch in (0, 1, 3):
        ds.set_epoch(epoch)
        got = collect(loader)
        assert len(got) == 2 and all(same(b, ds.batch(i, epoch=epoch)) for i, b in enumerate(got))


def test_epochs_and_batch_indices_are_whole_numbers():
    ds = dataset()
    for call in (lambda: ds.set_epoch(1.5), lambda: ds.batch(1.7), lambda: ds.batch(0, epoch=0.5)):
        with pytest.raises(ValueError, match="is invalid: an integer >= 0"):
            call()
    ds.set_epoch(torch.tensor(2))  # an integer tensor is a whole number
    assert ds.epoch == 2
    with pytest.raises(TypeError, match=r"is an iterable dataset .* ds\.batch\(3, epoch\)"):
        ds[3]  # PyTorch's bare "Subclasses of Dataset should implement __getitem__" before


def test_writer_reader_round_trip(tmp_path):
    ds = dataset("data.spectrum=true")
    path = write_dataset(tmp_path / "test.pt", ds, batches=3)
    saved = SavedRangeDataset(path)
    assert len(saved) == 12
    ref = [ds.batch(b) for b in range(3)]
    for k in ref[0]:
        assert torch.equal(saved.tensors[k], torch.cat([r[k] for r in ref]))
    item = saved[5]
    assert torch.equal(item["x"], ref[1]["x"][1]) and float(item["range_m"]) == float(ref[1]["range_m"][1])
    assert saved.config.sim.fidelity == "beat" and saved.config.system.pulse_length_s == 4e-6
    assert saved.data == ds.data and saved.meta["batches"] == 3
    # the saved config rebuilds the dataset
    again = RangeDataset(saved.config, saved.data)
    assert torch.equal(again.batch(2)["x"], ref[2]["x"])
    loader = DataLoader(saved, batch_size=5, shuffle=False)
    assert next(iter(loader))["x"].shape == (5,) + tuple(ref[0]["x"].shape[1:])


def test_as_channels():
    z = torch.randn(3, 2, 8, dtype=torch.complex64)
    c = as_channels(z)
    assert c.shape == (3, 4, 8) and torch.equal(c[:, 2], z.imag[:, 0])
    assert as_channels(torch.randn(3, 8)).shape == (3, 1, 8)


def load_example():
    path = ROOT / "examples" / "train_range_estimator.py"
    spec = importlib.util.spec_from_file_location("train_range_estimator", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_runs_tiny_and_its_loss_goes_down(tmp_path):
    ex = load_example()
    summary = ex.main(["--tiny", "--threads", "1", "--out", str(tmp_path)])
    losses = summary["losses"]
    assert len(losses) == 40
    assert sum(losses[-10:]) / 10 < 0.8 * sum(losses[:5]) / 5
    for f in ("rmse_vs_snr.csv", "rmse_vs_snr.png", "summary.json", "model.pt", "test_set.pt"):
        assert (tmp_path / f).exists()
    rows = summary["rows"]
    assert rows and all(math.isfinite(r["rmse_cnn_m"]) and r["crlb_m"] > 0 for r in rows)
    assert summary["rows"][-1]["rmse_zoom_m"] < 0.1  # the classical read-out at ~30 dB


# ---------------------------------------------------------------------------- multi-echo labels

ECHOES = ["data.targets=3", "data.present_probability=0.6", "data.input=spectrum", "data.low=20", "data.high=30",
          "data.batch_size=64"]


def test_multi_echo_labels_shapes_and_nan_padding():
    ds = dataset(*ECHOES, "data.echo_map=true")
    b = ds.batch(0)
    B, n, K = 64, 3, ds.window_bins
    for key in ("ranges_m", "beat_bins", "present", "input_power_w", "output_snr_db"):
        assert b[key].shape == (B, n), key
    assert "range_m" not in b and "detected" not in b and b["echo_map"].shape == (B, K)
    absent = ~b["present"]
    assert 0 < int(absent.sum()) < B * n  # 40 % absent of 192
    assert torch.isnan(b["ranges_m"][absent]).all() and torch.isnan(b["beat_bins"][absent]).all()
    assert not torch.isnan(b["ranges_m"][~absent]).any()
    assert torch.all(b["input_power_w"][absent] == 0) and torch.all(torch.isneginf(b["output_snr_db"][absent]))
    lo, hi = beat_window_m(ds.cfg, 2.0)
    r = b["ranges_m"][~absent]
    assert torch.all((r >= lo) & (r <= hi))
    # the echo map marks each present target's nearest bin, nothing else
    marks = b["echo_map"].sum(-1)
    nearest = torch.round(b["beat_bins"])
    distinct = torch.tensor([len({int(v) for v in row[~torch.isnan(row)]}) for row in nearest], dtype=torch.float32)
    assert torch.equal(marks, distinct)


def test_the_multi_echo_scene_is_the_labels():
    """Strong echoes (20-30 dB each): the integrated spectrum's power at each present target's
    nearest bin is more than 5 times the median bin (3.5 times the noise's mean: a noise bin
    exceeds it with probability exp(-3.5) = 3 %, so mislabelled bins would fail), however the
    targets' phases interfere; and the labels' powers are the scene's."""
    ds = dataset(*ECHOES)
    b = ds.batch(1)
    p = b["x"].abs().double() ** 2
    floor = p.median(-1, keepdim=True).values
    k = torch.round(torch.nan_to_num(b["beat_bins"], nan=0.0)).long().clamp(0, ds.window_bins - 1)
    at = p.gather(-1, k) / floor
    assert float(at[b["present"]].min()) > 5
    # the labels' strengths map back to their drawn output SNR (each alone, the shot noise of all)
    snr = output_snr_for_power(ds.cfg, b["input_power_w"], b["input_power_w"].sum(-1, keepdim=True))
    present = b["present"]
    assert torch.allclose(10 * torch.log10(snr[present]), b["output_snr_db"][present])


def test_multi_echo_batches_are_reproducible_and_seeded_per_epoch():
    a, c = dataset(*ECHOES).batch(2, epoch=1), dataset(*ECHOES).batch(2, epoch=1)
    assert a.keys() == c.keys() and all(torch.equal(a[k], c[k]) for k in a if k not in ("ranges_m", "beat_bins"))
    assert torch.equal(torch.isnan(a["ranges_m"]), torch.isnan(c["ranges_m"]))
    assert torch.equal(torch.nan_to_num(a["ranges_m"]), torch.nan_to_num(c["ranges_m"]))
    assert not torch.equal(torch.nan_to_num(a["ranges_m"]), torch.nan_to_num(dataset(*ECHOES).batch(2, epoch=2)["ranges_m"]))


def test_the_gaussian_echo_map():
    from torchladar.data import echo_map

    m = echo_map(torch.tensor([[3.25, math.nan], [1.0, 7.5]], dtype=torch.float64), 10, 1.5)
    k = torch.arange(10, dtype=torch.float64)
    g = lambda b: torch.exp(-(k - b) ** 2 / (2 * 1.5**2))  # noqa: E731
    assert torch.allclose(m[0].double(), g(3.25), atol=1e-7)
    assert torch.allclose(m[1].double(), torch.maximum(g(1.0), g(7.5)), atol=1e-7)


def test_what_a_dataset_cannot_hold_is_refused_and_its_modes_are_combined():
    """up_down's two spectra per sample, and one mode's tap of a receiver that combines M modes, are
    refused (the data set ran every pulse as an up chirp, and mode 0 alone); its spectrum is the
    modes' combination, as Simulator.run_chunk's."""
    from torchladar.config import ConfigError

    with pytest.raises(ConfigError, match="up_down' is not supported by torchladar.data"):
        dataset("system.chirp_direction=up_down", "sim.pulses=2")
    modes = ["system.receiver_modes=4", "system.mode_combining=incoherent", "receiver.estimator=parabolic"]
    with pytest.raises(ConfigError, match="a tap is one mode's signal"):
        dataset(*modes)
    ds = dataset(*modes, "data.input=spectrum")
    b = ds.batch(2)
    cfg = ds.cfg.copy()
    cfg.sim.seed = batch_seeds(0, 0, 2)[1]
    from torchladar.simulator import Simulator

    sim = Simulator.from_config(cfg, range_m=b["range_m"], input_power_w=b["input_power_w"])
    assert torch.equal(b["x"], sim.run_chunk(range(0, 4))[0])
    assert not torch.equal(b["x"], dataset("data.input=spectrum").batch(2)["x"])


def test_bad_strengths_and_files_get_clear_errors(tmp_path):
    for extra, message in ((["data.high=inf"], "data.high = inf is invalid: must be finite"),
                           (["data.low=-inf"], "data.low = -inf is invalid: must be finite"),
                           (["data.high=200"], "data.high = 200.0 dB is invalid .* beyond the shot-noise limit"),
                           (["data.targets=2", "data.label_sigma_bins=nan"], "data.label_sigma_bins = nan")):
        with pytest.raises(ValueError, match=message):  # at construction, not in a worker's first batch
            dataset(*extra)
    (tmp_path / "notes.txt").write_text("hello\n")
    torch.save([1, 2], tmp_path / "list.pt")
    for name, message in (("notes.txt", "torch.load failed"), ("list.pt", "it holds a list")):
        with pytest.raises(ValueError, match=f"is not a torchladar data set .*{message}"):
            SavedRangeDataset(tmp_path / name)


def test_one_target_default_is_unchanged_and_refusals():
    """data.targets = 1 draws exactly as before (the same batch as without the key); levels
    that do not sum several targets are refused by name."""
    assert same(dataset().batch(1), dataset("data.targets=1").batch(1))
    with pytest.raises(Exception, match="scene.targets"):
        RangeDataset.from_overrides(SHORT + ["sim.fidelity=beat", "receiver.detector=envelope", "sim.pulses=1",
                                             "data.targets=2", "data.batch_size=2"])
    with pytest.raises(ValueError, match="data.echo_map"):
        dataset("data.echo_map=true")


def python_blocks(path: Path) -> list[str]:
    """The ```python blocks of a markdown file, in order."""
    text, blocks = path.read_text(), []
    for part in text.split("```python\n")[1:]:
        blocks.append(part.split("```", 1)[0])
    return blocks


def test_the_code_of_docs_ml_runs_as_written():
    """docs/ml.md's gradient and dataset examples, copied as a reader would (the gradient one
    failed on sim.trials; the dataset one ran for hours at the thesis's pulse length)."""
    gradients, data = python_blocks(ROOT / "docs" / "ml.md")[:2]
    space: dict = {}
    exec(compile(gradients, "docs/ml.md (gradients)", "exec"), space)
    assert space["Y"].requires_grad and space["Y"].shape == (2, 428)
    space["Y"].abs().sum().backward()
    assert all(torch.isfinite(space[k].grad).all() for k in ("r", "p", "lo"))
    space = {}
    exec(compile(data, "docs/ml.md (datasets)", "exec"), space)
    assert space["epoch"] == 1 and space["x"].shape == (64, 2, 86)


def test_a_levels_warning_is_logged_once_per_dataset_not_per_batch(caplog):
    """Each batch builds a simulator; the envelope's beat level warns that it is linearised, which
    20 batches logged 20 times."""
    import logging

    with caplog.at_level(logging.WARNING, logger="torchladar"):
        ds = RangeDataset.from_overrides(SHORT + ["sim.fidelity=beat", "receiver.detector=envelope", "sim.pulses=1",
                                                  "data.batch_size=2", "data.low=10", "data.high=12"])
        for b in range(3):
            ds.batch(b)
    warned = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert warned and len(warned) == len(set(warned)), warned
