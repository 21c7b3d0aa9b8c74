#!/usr/bin/env python
"""Train a small 1-D CNN to read the range off the dechirped beat, and compare it with the
classical FFT-peak estimators and the Cramer-Rao bound across output SNR.

Data (:mod:`torchladar.data`): the ``beat`` level's dechirped signal (the ``mult`` tap) of the
linear I/Q receiver, one pulse, real/imag channels; ranges uniform over the gate's beat window,
output SNR uniform in dB over ``--snr-low .. --snr-high`` (-5 .. 30 dB: from well below the
FFT estimator's threshold to well above it). The default system is the short-pulse variant of
the thesis's (4 us chirp, 42 range bins of 0.577 m; positional ``key=value`` arguments override
any config key, e.g. ``system.pulse_length_s=40e-6 system.pri_s=100e-6 scene.gate_m=599.9e3`` for the 40 us
chirp).

The network (:class:`BeatCNN`): a convolution whose kernel spans the pulse, initialised to the
DFT on a quarter-bin grid over the beat window (frozen unless ``--learn-front-end``), then the
log energy per grid frequency, a four-layer 1-D CNN along that frequency axis, and a softmax
over the grid whose expectation is the estimate (the soft argmax of
:mod:`torchladar.differentiable`, trained with the mean squared range error: it learns the
posterior mean, which is what minimises the RMSE, so below threshold it falls back towards
the window's centre instead of jumping to a noise peak).

Training draws a pool of ``--train-samples`` samples once from the on-the-fly
:class:`~torchladar.data.RangeDataset` (through a DataLoader, ``--workers``) and takes random
minibatches from it (``--fresh`` draws new simulated batches every step instead: best on a GPU).
The test set is written to disk with :func:`~torchladar.data.write_dataset` and read back with
:class:`~torchladar.data.SavedRangeDataset`. Results: ``<out>/rmse_vs_snr.csv``,
``<out>/rmse_vs_snr.png``, ``<out>/summary.json``, ``<out>/model.pt``, ``<out>/test_set.pt``.

    python examples/train_range_estimator.py                  # default size (< 10 min on 2 CPU threads)
    python examples/train_range_estimator.py --tiny --out /tmp/x   # a few steps (the test suite)
    python examples/train_range_estimator.py --device auto    # a GPU when there is one
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import torch
from torch import nn
from torch.utils.data import DataLoader

from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.app import compose
from torchladar.data import RangeDataset, SavedRangeDataset, data_config, write_dataset
from torchladar.estimation import crlb_range_m, estimate_range_m

BASE = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990",
        "sim.fidelity=beat", "receiver.detector=iq", "sim.pulses=1", "sim.dtype=float32",
        "data.input=mult", "data.input_format=channels"]


class BeatCNN(nn.Module):
    """DFT-initialised front end (a conv spanning the pulse) -> log energy per grid frequency ->
    1-D CNN along frequency -> softmax over the grid -> expected beat position [window bins]."""

    def __init__(self, n: int, first_bin: int, lo_bin: float, hi_bin: float, oversample: int = 4,
                 channels: int = 16, kernel: int = 9, learn_front_end: bool = False):
        super().__init__()
        grid = torch.arange(lo_bin - 1, hi_bin + 1 + 1e-9, 1 / oversample, dtype=torch.float32)
        self.register_buffer("grid", grid)
        self.G = G = len(grid)
        self.front = nn.Conv1d(2, 2 * G, kernel_size=n, bias=False)
        t = torch.arange(n, dtype=torch.float64)
        ph = 2 * math.pi * (grid.double()[:, None] + first_bin) * t[None] / n
        w = torch.zeros(2 * G, 2, n, dtype=torch.float64)
        # Re and Im of x*exp(-j*ph) from the (Re x, Im x) channels
        w[:G, 0], w[:G, 1] = torch.cos(ph), torch.sin(ph)
        w[G:, 0], w[G:, 1] = -torch.sin(ph), torch.cos(ph)
        with torch.no_grad():
            self.front.weight.copy_((w / n).float())
        self.front.weight.requires_grad_(learn_front_end)
        pad = kernel // 2
        self.body = nn.Sequential(
            nn.Conv1d(1, channels, kernel, padding=pad), nn.GELU(),
            nn.Conv1d(channels, channels, kernel, padding=pad), nn.GELU(),
            nn.Conv1d(channels, channels, kernel, padding=pad), nn.GELU(),
            nn.Conv1d(channels, 1, kernel, padding=pad))

    @staticmethod
    def normalise(x: torch.Tensor) -> torch.Tensor:
        return x / x.pow(2).mean(dim=(1, 2), keepdim=True).clamp_min(1e-30).sqrt()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.front(self.normalise(x))[..., 0]
        energy = torch.log(z[:, :self.G] ** 2 + z[:, self.G:] ** 2 + 1e-4)
        logits = self.body(energy.unsqueeze(1))[:, 0]
        return (torch.softmax(logits, dim=-1) * self.grid).sum(-1)


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="config overrides key=value (data.* for the dataset)")
    p.add_argument("--device", default="cpu", help="cpu | cuda | auto (default cpu)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--workers", type=int, default=0, help="DataLoader workers for the training pool")
    p.add_argument("--train-samples", type=int, default=24000)
    p.add_argument("--test-samples", type=int, default=6000)
    p.add_argument("--steps", type=int, default=1200)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--snr-low", type=float, default=-5.0)
    p.add_argument("--snr-high", type=float, default=30.0)
    p.add_argument("--snr-step", type=float, default=2.5, help="width of the SNR buckets of the table")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--learn-front-end", action="store_true", help="train the DFT-initialised front end too")
    p.add_argument("--fresh", action="store_true", help="simulate new batches every step (no pool)")
    p.add_argument("--tiny", action="store_true", help="a few steps at a tiny size (tests)")
    p.add_argument("--out", default="runs/ml_example", help="output directory")
    p.add_argument("--figure", default=None, help="also write the figure here (e.g. docs/figures/ml_rmse_vs_snr.png)")
    a = p.parse_args(argv)
    if a.tiny:
        a.train_samples, a.test_samples, a.steps, a.batch = 256, 128, 40, 64
    return a


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def gen_batch(samples: int) -> int:
    return max(1, min(500, samples))


def main(argv=None) -> dict:
    a = parse(argv)
    torch.set_num_threads(a.threads)
    device = resolve_device(a.device)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    sim_dev = f"sim.device={'cuda' if device.type == 'cuda' else 'cpu'}"
    common = BASE + [sim_dev, f"data.low={a.snr_low}", f"data.high={a.snr_high}"] + list(a.overrides)
    t_start = time.perf_counter()
    timings = {}

    # ------------------------------------------------------------------ data: pool and test set
    sim_overrides = [o for o in common if not o.startswith("data.")]
    data_overrides = [o for o in common if o.startswith("data.")]
    base_cfg = compose(sim_overrides)  # once: every dataset below shares it

    def make(samples: int, seed: int, *extra: str) -> RangeDataset:
        gb = gen_batch(samples)
        return RangeDataset(base_cfg, data_config(data_overrides + [f"batch_size={gb}", f"seed={seed}",
                                                                    f"batches_per_epoch={math.ceil(samples / gb)}",
                                                                    *extra]))

    train = make(a.train_samples, a.seed, "estimate=false")
    test_ds = make(a.test_samples, a.seed + 1_000_003, "spectrum=true")
    cfg = train.cfg
    s = cfg.system
    k = s.chirp_bandwidth_hz / s.pulse_length_s
    bin_m = SPEED_OF_LIGHT_M_S / (2 * k * s.pulse_length_s)
    lo_m, hi_m = train.range_window_m
    first = train.window_first_bin

    def to_bin(r):  # range [m] -> beat position in window bins
        return 2 * k * (r - cfg.scene.gate_m) / SPEED_OF_LIGHT_M_S * s.pulse_length_s - first

    def to_range(pos):  # window bins -> range [m] (eq. 3-22)
        return cfg.scene.gate_m + SPEED_OF_LIGHT_M_S * (pos + first) / s.pulse_length_s / (2 * k)

    lo_bin, hi_bin = to_bin(lo_m), to_bin(hi_m)

    t0 = time.perf_counter()
    xs, ys = [], []
    if not a.fresh:
        workers = a.workers if device.type == "cpu" else 0
        for batch in DataLoader(train, batch_size=None, num_workers=workers):
            xs.append(batch["x"])
            ys.append(batch["beat_bin"].float())
        pool_x, pool_y = torch.cat(xs)[:a.train_samples].to(device), torch.cat(ys)[:a.train_samples].to(device)
    timings["train_data_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    test_path = write_dataset(out / "test_set.pt", test_ds)
    test = SavedRangeDataset(test_path).tensors
    timings["test_data_s"] = time.perf_counter() - t0

    # -------------------------------------------------------------------------------- training
    torch.manual_seed(a.seed)
    n = test["x"].shape[-1]
    model = BeatCNN(n, train.window_first_bin, lo_bin, hi_bin,
                    learn_front_end=a.learn_front_end).to(device)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=a.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=a.steps)
    gen = torch.Generator(device="cpu").manual_seed(a.seed)
    fresh = None
    if a.fresh:
        extra = [f"batch_size={a.batch}", f"seed={a.seed}", f"batches_per_epoch={a.steps}", "estimate=false"]
        stream = RangeDataset(base_cfg, data_config(data_overrides + extra))
        fresh = iter(stream)
    losses = []
    t0 = time.perf_counter()
    model.train()
    for step in range(a.steps):
        if fresh is not None:
            b = next(fresh)
            x, y = b["x"].to(device), b["beat_bin"].float().to(device)
        else:
            idx = torch.randint(0, len(pool_x), (a.batch,), generator=gen).to(device)
            x, y = pool_x[idx], pool_y[idx]
        loss = nn.functional.mse_loss(model(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if (step + 1) % max(1, a.steps // 10) == 0:
            recent = sum(losses[-max(1, a.steps // 10):]) / max(1, min(len(losses), a.steps // 10))
            print(f"step {step + 1:5d}/{a.steps}  loss {recent:8.3f} bins^2  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    timings["train_s"] = time.perf_counter() - t0

    # ------------------------------------------------------------------------------ evaluation
    t0 = time.perf_counter()
    model.eval()
    with torch.no_grad():
        pred_bin = torch.cat([model(test["x"][i:i + 1024].to(device)).cpu()
                              for i in range(0, len(test["x"]), 1024)]).double()
    truth = test["range_m"]
    spectrum_args = (first, 1 / s.pulse_length_s, k, cfg.scene.gate_m)
    est = {
        "cnn": to_range(pred_bin),
        "candan": estimate_range_m(test["spectrum"], *spectrum_args, "candan", test_ds.dft_length),
        "zoom": estimate_range_m(test["spectrum"], *spectrum_args, "zoom", test_ds.dft_length),
        "window_centre": torch.full_like(truth, 0.5 * (lo_m + hi_m)),
    }
    snr_db = test["output_snr_db"]
    crlb = crlb_range_m(10 ** (snr_db / 10), bin_m)
    rows = []
    edges = torch.arange(a.snr_low, a.snr_high + 1e-9, a.snr_step, dtype=torch.float64)
    for lo, hi in zip(edges[:-1].tolist(), edges[1:].tolist()):
        m = (snr_db >= lo) & (snr_db < hi) if hi < a.snr_high else (snr_db >= lo) & (snr_db <= hi)
        if int(m.sum()) == 0:
            continue
        rms = lambda e: float(torch.sqrt(torch.mean((e[m] - truth[m]) ** 2)))  # noqa: E731
        row = {"snr_low_db": lo, "snr_high_db": hi, "snr_mean_db": float(snr_db[m].mean()), "n": int(m.sum())}
        for name, e in est.items():
            row[f"rmse_{name}_m"] = rms(e)
        row["crlb_m"] = float(torch.sqrt(torch.mean(crlb[m] ** 2)))
        row["detection_probability"] = float(test["detected"][m].double().mean())
        rows.append(row)
    timings["eval_s"] = time.perf_counter() - t0
    with open(out / "rmse_vs_snr.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    figure = plot(rows, bin_m, out / "rmse_vs_snr.png", a)
    if a.figure:
        Path(a.figure).parent.mkdir(parents=True, exist_ok=True)
        plot(rows, bin_m, Path(a.figure), a)
    torch.save({"state_dict": model.state_dict(), "n": n, "first_bin": first, "lo_bin": lo_bin, "hi_bin": hi_bin},
               out / "model.pt")
    timings["total_s"] = time.perf_counter() - t_start
    overall = {name: float(torch.sqrt(torch.mean((e - truth) ** 2))) for name, e in est.items()}
    summary = {"args": vars(a), "device": str(device), "threads": torch.get_num_threads(),
               "train_samples": a.train_samples, "test_samples": len(truth), "steps": a.steps,
               "timings_s": timings, "rmse_overall_m": overall, "bin_m": bin_m, "rows": rows,
               "loss_first": losses[:10], "loss_last": losses[-10:], "figure": str(figure)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print_table(rows, bin_m)
    print(f"total {timings['total_s']:.1f} s (train data {timings['train_data_s']:.1f} s, test data "
          f"{timings['test_data_s']:.1f} s, training {timings['train_s']:.1f} s, evaluation {timings['eval_s']:.1f} s)"
          f" on {device} with {torch.get_num_threads()} thread(s); results in {out}")
    summary["losses"] = losses
    return summary


def print_table(rows, bin_m):
    print(f"{'SNR [dB]':>12} {'n':>5} {'CNN':>9} {'candan':>9} {'zoom':>9} {'CRLB':>9} {'centre':>9}   (RMSE, m)")
    for r in rows:
        print(f"{r['snr_low_db']:5.1f}..{r['snr_high_db']:5.1f} {r['n']:5d} {r['rmse_cnn_m']:9.4f} "
              f"{r['rmse_candan_m']:9.4f} {r['rmse_zoom_m']:9.4f} {r['crlb_m']:9.4f} {r['rmse_window_centre_m']:9.4f}")
    print(f"(one range bin = {bin_m:.4f} m)")


def plot(rows, bin_m, path: Path, a) -> Path:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    snr = [r["snr_mean_db"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.semilogy(snr, [r["rmse_cnn_m"] for r in rows], "o-", label="1-D CNN (beat samples)")
    ax.semilogy(snr, [r["rmse_candan_m"] for r in rows], "s--", label="FFT peak + Candan")
    ax.semilogy(snr, [r["rmse_zoom_m"] for r in rows], "^--", label="FFT peak + zoom (ML)")
    ax.semilogy(snr, [r["crlb_m"] for r in rows], "k-", label="CRLB (crlb_range_m)")
    ax.semilogy(snr, [r["rmse_window_centre_m"] for r in rows], ":", color="grey", label="window centre (no data)")
    ax.axhline(bin_m, color="grey", lw=0.5)
    ax.text(snr[0], bin_m * 1.08, "one range bin", color="grey", fontsize=8)
    ax.set_xlabel("output SNR [dB] (stretch formula, bin-centred)")
    ax.set_ylabel("range RMSE [m]")
    ax.set_title(f"range read-out, beat level, I/Q receiver, 1 pulse ({a.train_samples} training samples, "
                 f"{a.steps} steps)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


if __name__ == "__main__":
    main(sys.argv[1:])
