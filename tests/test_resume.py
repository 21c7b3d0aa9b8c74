"""Runs that lose nothing: an interrupted run leaves its finished chunks, marked partial, and a
rerun resumes from them to the uninterrupted result."""

from __future__ import annotations

import json
from pathlib import Path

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


def test_the_lock_keeps_the_holders_files_after_its_process_id(tmp_path):
    """The lock's first line stays the process id (the stale-lock check reads it); the holder's
    kept files follow as JSON, a refused run puts them back from there, and the holder rewrites
    any that differ before it lets go of the lock."""
    import os

    from torchladar.app import LOCK, DirectoryInUse, restore_kept, run_lock

    keep = {".hydra/overrides.yaml": "- MARKER=1\n", ".hydra/config.yaml": "sim:\n  trials: 2\n"}
    (tmp_path / ".hydra").mkdir()
    for name, text in keep.items():  # as Hydra wrote them for the holder
        (tmp_path / name).write_text(text)
    with run_lock(tmp_path, keep=keep):
        first, _, rest = (tmp_path / LOCK).read_text().partition("\n")
        assert int(first) == os.getpid() and json.loads(rest) == {"keep": keep}
        with pytest.raises(DirectoryInUse):
            with run_lock(tmp_path):
                pass
        (tmp_path / ".hydra" / "overrides.yaml").write_text("- sim.trials=3\n")  # what Hydra did for the refused run
        restore_kept(tmp_path)
        assert (tmp_path / ".hydra" / "overrides.yaml").read_text() == keep[".hydra/overrides.yaml"]
        (tmp_path / ".hydra" / "config.yaml").write_text("clobbered\n")  # a refused run that died first
    assert {k: (tmp_path / k).read_text() for k in keep} == keep and not (tmp_path / LOCK).exists()
    (tmp_path / LOCK).write_text("999999999\n" + json.dumps({"keep": keep}))  # a stale lock of the new form
    with run_lock(tmp_path):
        assert (tmp_path / LOCK).read_text() == str(os.getpid())  # the Python API keeps nothing
    restore_kept(tmp_path)  # no lock: nothing to put back, no error


@pytest.mark.parametrize("hard_links", [True, False])
def test_the_lock_appears_with_its_process_id_already_in_it(tmp_path, monkeypatch, hard_links):
    """A lock seen empty would be taken for a stale one (no process id) and taken over: the lock is
    a hard link to a file written first, so it appears whole; without hard links, an exclusive create."""
    import os

    from torchladar import app

    seen = []
    link = os.link

    def watched_link(src, dst):
        if not hard_links:
            raise OSError("no hard links on this file system")
        link(src, dst)
        seen.append(Path(dst).read_text())  # what another run reading the lock now would find

    monkeypatch.setattr(os, "link", watched_link)
    with app.run_lock(tmp_path, keep={".hydra/config.yaml": "x: 1\n"}):
        assert app._lock_pid(tmp_path / app.LOCK) == os.getpid()
        with pytest.raises(app.DirectoryInUse, match=f"process {os.getpid()}"):
            with app.run_lock(tmp_path):
                pass
    assert seen == ([f"{os.getpid()}\n" + json.dumps({"keep": {".hydra/config.yaml": "x: 1\n"}}) + "\n"]
                    if hard_links else [])
    assert sorted(p.name for p in tmp_path.iterdir()) == [".hydra"]  # no lock and no temporary file left


def test_a_refused_run_leaves_the_live_runs_hydra_files_as_it_wrote_them(tmp_path):
    """docs/sweeps.md (Resume): a second run in a live run's directory exits 2 and leaves the
    directory as the live run has it, though Hydra rewrote .hydra/ before torchladar saw the lock."""
    import os
    import subprocess
    import sys

    from torchladar.app import LOCK

    run_dir = tmp_path / "run"
    spy = tmp_path / "lock.copy"
    # the first run records its lock as it runs: the kept files must be those Hydra wrote
    code = ("import sys, shutil, torchladar.app as a\n"
            "real = a._locked_job\n"
            f"def spy(cfg, out, h):\n    shutil.copy(out / a.LOCK, {str(spy)!r})\n    return real(cfg, out, h)\n"
            "a._locked_job = spy\n"
            "sys.argv = ['torchladar'] + sys.argv[1:]\n"
            "a.main()\n")
    base = ["sim.fidelity=budget", "sim.plots=false", f"hydra.run.dir={run_dir}"]
    first = subprocess.run([sys.executable, "-c", code, "sim.trials=2", *base], capture_output=True, text=True,
                           timeout=300)
    assert first.returncode == 0, first.stderr
    kept = json.loads(spy.read_text().partition("\n")[2])["keep"]
    hydra_dir = run_dir / ".hydra"
    written = {f".hydra/{p.name}": p.read_text() for p in hydra_dir.glob("*.yaml")}
    assert kept == written and set(kept) == {f".hydra/{n}.yaml" for n in ("config", "hydra", "overrides")}
    assert not (run_dir / LOCK).exists()
    before = (run_dir / "results.json").stat().st_mtime_ns

    (run_dir / LOCK).write_text(f"{os.getpid()}\n" + json.dumps({"keep": kept}))  # this process: the live holder
    second = subprocess.run([sys.executable, "-m", "torchladar", "sim.trials=3", *base], capture_output=True,
                            text=True, timeout=300)
    assert second.returncode == 2 and "is in use by another torchladar run" in second.stderr
    assert {f".hydra/{p.name}": p.read_text() for p in hydra_dir.glob("*.yaml")} == written
    assert "sim.trials=2" in (hydra_dir / "overrides.yaml").read_text()  # what torchladar.collect reads
    assert (run_dir / "results.json").stat().st_mtime_ns == before and not (run_dir / "error.txt").exists()


def test_a_job_removes_the_half_written_files_of_a_killed_run(cfg, tmp_path):
    """A run killed while it wrote results.json or per_trial.parquet (to a temporary file, then
    renamed) leaves the temporary file; the next job in that directory removes it."""
    from types import SimpleNamespace

    from hydra.types import RunMode

    from torchladar.app import _locked_job

    killed = [tmp_path / ".results.json.4242.tmp", tmp_path / ".per_trial.parquet.4242.tmp"]
    for path in killed:
        path.write_text("half")
    keep = tmp_path / ".other.4242.tmp"  # not one of the run's files: left alone
    keep.write_text("x")
    _locked_job(cfg("sim.trials=2", "sim.pulses=1", "sim.fidelity=budget"), tmp_path, SimpleNamespace(mode=RunMode.RUN))
    assert (tmp_path / "results.json").exists() and not any(p.exists() for p in killed) and keep.exists()
