"""Dataset generation throughput per fidelity level, and eager against ``torch.compile``.

    python -m benchmarks.data_throughput [throughput|compile|images] [--threads N] [--batches N] [--device D]

``throughput`` (the default): samples per second of :meth:`torchladar.data.RangeDataset.batch`
per fidelity level (I/Q receiver, one pulse, input ``mult`` as real/imag channels), for the
short-pulse test system (4 us) and the thesis's chirp (40 us). ``compile``: eager against
``torch.compile`` (default inductor backend) on the CPU for the parts of the simulator a
training loop calls. ``images``: seconds per range image of
:class:`torchladar.range_images.RangeImageDataset` (8 x 8 and 16 x 16 pixels, 16 footprint samples).
Each prints a markdown table for docs/ml.md.
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Callable, Iterator, Sequence

import torch

from torchladar.app import compose
from torchladar.data import RangeDataset
from torchladar.signal import Signal
from torchladar.simulator import Simulator

from benchmarks.machine import cpu_model, loadavg

SHORT_PULSE = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990"]


def throughput(overrides: Sequence[str], batches: int = 3, warmup: int = 1) -> dict[str, Any]:
    """Samples per second of :meth:`RangeDataset.batch` (after ``warmup`` batches), in-process."""
    ds = RangeDataset.from_overrides(list(overrides))
    for b in range(warmup):
        ds.batch(b)
    sync = torch.cuda.synchronize if ds.device.type == "cuda" else (lambda: None)
    sync()
    t0 = time.perf_counter()
    for b in range(warmup, warmup + batches):
        out = ds.batch(b)
    sync()
    dt = time.perf_counter() - t0
    return {"samples_per_s": batches * ds.data.batch_size / dt, "batch_size": ds.data.batch_size,
            "input_shape": list(out["x"].shape[1:]), "device": str(ds.device), "seconds": dt}


def _interleaved(a, b, reps: int = 15) -> tuple[float, float, float]:
    """Best times of ``a`` and ``b`` timed alternately (after two warm-up calls each), and the
    median of the per-round ratios ``t_a/t_b``: robust to a machine whose load changes."""
    for _ in range(2):
        a()
        b()
    ta, tb = [], []
    for _ in range(reps):
        for f, ts in ((a, ta), (b, tb)):
            t = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t)
    ratios = sorted(x / y for x, y in zip(ta, tb))
    return min(ta), min(tb), ratios[len(ratios) // 2]


def compile_case(name: str, fn: Callable, args: tuple, reps: int = 15,
                 grad_of: torch.Tensor | None = None) -> dict[str, Any]:
    """One row of :func:`compile_check`: ``fn(*args)`` eager against ``torch.compile(fn)`` (and
    the gradient with respect to ``grad_of`` through both, if given); an error is reported in
    the row, not raised."""
    torch._dynamo.reset()
    eager = lambda: fn(*args)  # noqa: E731
    ref = eager()
    t0 = time.perf_counter()
    compiled = torch.compile(fn)
    row: dict[str, Any] = {"case": name}
    try:
        out = compiled(*args)
        row["compile_s"] = time.perf_counter() - t0
        a, b = (ref[0], out[0]) if isinstance(ref, tuple) else (ref, out)
        row["max_rel_diff"] = float((a - b).abs().max() / a.abs().max())
        row["eager_s"], row["compiled_s"], row["speedup"] = _interleaved(eager, lambda: compiled(*args), reps)
        ex = torch._dynamo.explain(fn)(*args)
        row["graphs"], row["graph_breaks"] = ex.graph_count, ex.graph_break_count
        row["break_reasons"] = sorted({str(r.reason).split("\n")[0][:90] for r in ex.break_reasons})
        if grad_of is not None:
            x = grad_of.detach().clone().requires_grad_(True)
            g_e = torch.autograd.grad(fn(x).abs().pow(2).sum(), x)[0]
            g_c = torch.autograd.grad(compiled(x).abs().pow(2).sum(), x)[0]
            row["grad_max_rel_diff"] = float((g_e - g_c).abs().max() / g_e.abs().max())
    except Exception as e:  # noqa: BLE001 - report, do not hide
        row["error"] = f"{type(e).__name__}: {str(e).splitlines()[0][:200]}"
    return row


def compile_cases() -> Iterator[tuple[str, Callable, tuple, torch.Tensor | None]]:
    """``(name, fn, args, grad_of)`` of each case, built lazily (one level alive at a time, as
    the cases run): the beat level's per-trial tone and ``run_chunk``, the passband receiver's
    stage chain after BPF1 (both detectors, with a gradient) and the baseband ``run_chunk``."""
    B = 64
    cfg = compose(SHORT_PULSE + ["sim.fidelity=beat", "receiver.detector=iq", f"sim.trials={B}", "sim.pulses=1",
                                 "sim.device=cpu"])
    r = torch.linspace(599995.0, 600010.0, B, dtype=torch.float64)
    sim = Simulator.from_config(cfg, range_m=r, input_power_w=torch.full((B,), 1e-11, dtype=torch.float64))
    yield f"beat tone_bins, {B} per-trial scenes (4 us)", sim.level.tone_bins, (sim.scene,), None
    yield (f"beat run_chunk, {B} per-trial scenes + noise, tap mult",
           lambda: sim.level.run_chunk(range(0, B), ("mult",)), (), None)
    for det in ("envelope", "iq"):
        cfg = compose(SHORT_PULSE + ["sim.fidelity=passband", f"receiver.detector={det}", "sim.trials=8",
                                     "sim.pulses=1", "sim.device=cpu"])
        lvl = Simulator.from_config(cfg).level
        n, fs = lvl.n, lvl.sample_rate_hz
        g = torch.Generator().manual_seed(0)
        z = torch.randn(8, 1, n // 2 + 1, 2, generator=g)
        z = torch.view_as_complex(z)

        def chain(spec, lvl=lvl, n=n, fs=fs):
            return lvl.receiver.back_end(Signal.from_spectrum(spec, n, fs, False), (), {})

        yield f"passband {det} receiver after BPF1 (stage modules), 8 x {n} samples", chain, (z,), z
    cfg = compose(SHORT_PULSE + ["sim.fidelity=baseband", "receiver.detector=iq", "sim.trials=16", "sim.pulses=1",
                                 "sim.device=cpu"])
    lvl_bb = Simulator.from_config(cfg, input_power_w=1e-11).level
    yield ("baseband run_chunk (iq), 16 trials with noise, tap mult",
           lambda: lvl_bb.run_chunk(range(0, 16), ("mult",)), (), None)


def compile_check(reps: int = 15) -> list[dict[str, Any]]:
    """Eager against ``torch.compile`` (default inductor backend) on the CPU, for the parts of
    the simulator a training loop calls (:func:`compile_cases`). Returns one row per case."""
    return [compile_case(name, fn, args, reps, grad_of) for name, fn, args, grad_of in compile_cases()]


def print_compile_table(rows: Sequence[dict[str, Any]]) -> None:
    print("| case | eager (best) | compiled (best) | speed-up (median of alternating rounds) | first call "
          "(compile) | graphs / breaks | max rel. diff |")
    print("| --- | ---: | ---: | ---: | ---: | --- | ---: |")
    for r in rows:
        if "error" in r:
            print(f"| {r['case']} | fails: {r['error']} | | | | | |", flush=True)
            continue
        grad = f"; grad {r['grad_max_rel_diff']:.1e}" if "grad_max_rel_diff" in r else ""
        print(f"| {r['case']} | {r['eager_s'] * 1e3:.1f} ms | {r['compiled_s'] * 1e3:.1f} ms | "
              f"{r['speedup']:.2f}x | {r['compile_s']:.1f} s | {r['graphs']} / "
              f"{r['graph_breaks']} | {r['max_rel_diff']:.1e}{grad} |", flush=True)
        if r["break_reasons"]:
            print(f"|   breaks: {'; '.join(r['break_reasons'])} | | | | | | |", flush=True)


def print_throughput_table(device: str, batches: int) -> None:
    common = ["receiver.detector=iq", "sim.pulses=1", f"sim.device={device}", "data.input=mult",
              "data.input_format=channels"]
    cases = [
        ("beat", "4 us", SHORT_PULSE + ["sim.fidelity=beat", "data.batch_size=256"]),
        ("beat", "40 us (thesis)", ["sim.fidelity=beat", "data.batch_size=64"]),
        ("baseband", "4 us", SHORT_PULSE + ["sim.fidelity=baseband", "data.batch_size=64"]),
        ("baseband", "40 us (thesis)", ["sim.fidelity=baseband", "data.batch_size=16"]),
        ("passband", "4 us", SHORT_PULSE + ["sim.fidelity=passband", "data.batch_size=16"]),
        ("passband", "40 us (thesis)", ["sim.fidelity=passband", "data.batch_size=4"]),
    ]
    print("| level | pulse | batch | input (per sample) | samples/s |")
    print("| --- | --- | ---: | --- | ---: |")
    for level, pulse, ov in cases:
        r = throughput(common + ov, batches=batches)
        print(f"| {level} | {pulse} | {r['batch_size']} | {r['input_shape']} | {r['samples_per_s']:.0f} |", flush=True)


def image_seconds(pixels: int, images: int = 3, device: str = "cpu") -> list[float]:
    """Seconds per image of :class:`RangeImageDataset` (``pixels`` squared, after one warm-up image)."""
    from torchladar.range_images import RangeImageDataset

    ds = RangeImageDataset.from_overrides([f"experiment.scan_pixels={pixels}", f"sim.device={device}"],
                                          images=images + 1)
    ds.image(images)  # warm-up: imports, the first composition
    out = []
    for i in range(images):
        t0 = time.perf_counter()
        ds.image(i)
        out.append(time.perf_counter() - t0)
    return out


def print_image_table(device: str, images: int) -> None:
    print("| pixels | scatterers per pixel | seconds per image (each of the images) |")
    print("| --- | --- | --- |")
    for pixels in (8, 16):
        times = image_seconds(pixels, images, device)
        print(f"| {pixels} x {pixels} | 32 | {', '.join(f'{t:.2f}' for t in times)} |", flush=True)


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m benchmarks.data_throughput [throughput|compile]``: generation throughput per
    fidelity level, or eager against torch.compile; markdown tables for docs/ml.md."""
    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("what", nargs="?", default="throughput", choices=("throughput", "compile", "images"))
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--batches", type=int, default=3)
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"machine: {cpu_model()}, {torch.get_num_threads()} torch thread(s) of {torch.multiprocessing.cpu_count()} "
          f"CPUs; torch {torch.__version__}; device {args.device}; load average {' '.join(loadavg()) or '?'}")
    if args.what == "compile":
        print_compile_table(compile_check())
    elif args.what == "images":
        print_image_table(args.device, args.batches)
    else:
        print_throughput_table(args.device, args.batches)


if __name__ == "__main__":
    main()
