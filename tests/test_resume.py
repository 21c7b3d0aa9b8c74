"""Runs that lose nothing: an interrupted run leaves its finished chunks, marked partial, and a
rerun resumes from them to the uninterrupted result."""

from __future__ import annotations

import json

import pytest
import torch

from torchladar.simulator import Simulator


def test_interrupted_run_resumes_to_the_same_result(short_cfg, tmp_path):
    cfg = short_cfg("sim.trials=6", "sim.pulses=2", "sim.max_memory_gb=0.006", "receiver.detector=iq")
    reference = Simulator.from_config(cfg, input_power_w=1e-10).run()

    sim = Simulator.from_config(cfg, input_power_w=1e-10)
    assert sim.chunk_trials() < 6
    calls = {"n": 0}
    real = sim.level.run_chunk

    def crash_after_two(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt("simulated interrupt")
        return real(*args, **kwargs)

    sim.level.run_chunk = crash_after_two
    with pytest.raises(KeyboardInterrupt):
        sim.run(checkpoint_dir=tmp_path / "partial")
    marker = json.loads((tmp_path / "partial" / "PARTIAL.json").read_text())
    assert marker["status"] == "partial" and marker["chunks_done"] == 2

    again = Simulator.from_config(cfg, input_power_w=1e-10)
    computed = {"n": 0}
    real2 = again.level.run_chunk

    def counting(*args, **kwargs):
        computed["n"] += 1
        return real2(*args, **kwargs)

    again.level.run_chunk = counting
    out = again.run(checkpoint_dir=tmp_path / "partial")
    assert out.results["resumed_chunks"] == 2
    assert computed["n"] == marker["chunks_total"] - 2
    assert torch.equal(out.spectrum, reference.spectrum)
    assert not (tmp_path / "partial").exists()  # removed once complete


def test_checkpoints_of_another_configuration_are_not_reused(short_cfg, tmp_path):
    base = ["sim.trials=4", "sim.pulses=1", "sim.max_memory_gb=0.0025"]
    sim = Simulator.from_config(short_cfg(*base), input_power_w=1e-10)
    real = sim.level.run_chunk
    sim.level.run_chunk = lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()) if a[0].start > 0 else real(*a, **k)
    with pytest.raises(KeyboardInterrupt):
        sim.run(checkpoint_dir=tmp_path / "p")
    other = Simulator.from_config(short_cfg(*base, "sim.seed=7"), input_power_w=1e-10).run(checkpoint_dir=tmp_path / "p")
    assert other.results["resumed_chunks"] == 0


@pytest.mark.parametrize("damage", [b"", b"garbage, not a checkpoint", "truncate"])
def test_a_damaged_chunk_is_moved_aside_and_recomputed(short_cfg, tmp_path, damage):
    cfg = short_cfg("sim.trials=6", "sim.pulses=2", "sim.max_memory_gb=0.006", "receiver.detector=iq")
    reference = Simulator.from_config(cfg, input_power_w=1e-10).run()
    first = Simulator.from_config(cfg, input_power_w=1e-10)
    first.run(checkpoint_dir=tmp_path / "partial", keep_checkpoints=True)
    chunks = sorted((tmp_path / "partial").glob("chunk_*.pt"))
    assert len(chunks) >= 2
    bad = chunks[1]
    bad.write_bytes(bad.read_bytes()[:100] if damage == "truncate" else damage)
    out = Simulator.from_config(cfg, input_power_w=1e-10).run(checkpoint_dir=tmp_path / "partial")
    assert out.results["corrupt_chunks_recomputed"] == 1
    assert out.results["resumed_chunks"] == len(chunks) - 1
    assert torch.equal(out.spectrum, reference.spectrum)


def test_resume_false_recomputes_and_partial_goes_only_after_the_results(cfg, tmp_path):
    from torchladar.app import run

    c = cfg("sim.trials=2", "sim.pulses=1", "sim.fidelity=beat", "sim.resume=false")
    stale = tmp_path / "partial"
    stale.mkdir()
    (stale / "chunk_000000000_0123456789abcdef.pt").write_bytes(b"an old run's chunk")
    results = run(c, tmp_path, echo=lambda *_: None)
    assert results["simulation"]["resumed_chunks"] == 0 and results["simulation"]["corrupt_chunks_recomputed"] == 0
    assert (tmp_path / "results.json").exists() and not stale.exists()


def test_a_second_run_in_the_same_directory_is_refused_and_a_stale_lock_taken_over(cfg, tmp_path):
    import os

    from torchladar.app import LOCK, DirectoryInUse, run

    c = cfg("sim.trials=2", "sim.pulses=1", "sim.fidelity=budget")
    (tmp_path / LOCK).write_text(str(os.getpid()))  # a live process holds it
    with pytest.raises(DirectoryInUse, match="in use by another torchladar run"):
        run(c, tmp_path, echo=lambda *_: None)
    assert not (tmp_path / "results.json").exists()
    (tmp_path / LOCK).write_text("999999999")  # a process that does not exist: the lock is stale
    run(c, tmp_path, echo=lambda *_: None)
    assert (tmp_path / "results.json").exists() and not (tmp_path / LOCK).exists()
