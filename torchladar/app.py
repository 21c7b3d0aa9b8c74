"""The Hydra application: ``python -m torchladar`` (or the ``torchladar`` console script).

Composes ``config.yaml`` of the package's config module ``torchladar/conf/`` (Hydra search path
``pkg://torchladar.conf``) with the command-line overrides, validates it, logs the link budget,
runs the simulation at the configured fidelity and writes ``results.json`` (and figures) into the
run directory, ``runs/<date>/<time>/`` (``runs/multirun/...`` for ``-m``). What it reports goes
through the ``torchladar`` logger to the console and the run directory's ``app.log``
(:mod:`torchladar.logs`).

``results.json`` is written atomically (a temporary file, then ``os.replace``) with a top-level
``"complete": true``, so a file that exists is whole. With ``sim.resume=true`` (the default) a job
whose run directory already holds complete results for the same configuration is skipped:
rerunning a sweep into the same ``hydra.sweep.dir`` computes only the jobs that are not done.
A job that fails leaves ``error.txt`` (and no ``results.json``) in its run directory; in a
multirun a configuration error fails that job only, and the launcher goes on with the others.
"""

from __future__ import annotations

import contextlib
import copy
import json
import logging
import os
import sys
import traceback
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from torchladar.compose import CONF_DIR, CONF_MODULE, compose  # noqa: F401 - re-exported: torchladar.app.compose
from torchladar.callbacks import collect_unfinished
from torchladar.checkpoints import Checkpoints
from torchladar.config import ConfigError, register_configs
from torchladar.validation import check_overrides, validate
from torchladar.link_budget import LinkBudget
from torchladar.objective import check_keys as check_objective_keys, objective
from torchladar.per_trial import DETECTIONS_FILE, FILE
from torchladar.resources import check_disk, per_trial_bytes
from torchladar.logs import console_unless_configured
from torchladar.units import finite_or_null

log = logging.getLogger("torchladar")

register_configs()


def run(cfg: DictConfig, out_dir: Path | None = None, echo=log.info, lock: bool = True) -> dict[str, Any]:
    """Validate ``cfg``, evaluate the budget, simulate, and write ``results.json`` to ``out_dir``
    (which one run at a time may use: :func:`run_lock`; ``lock=False`` when the caller holds it).

    The plan, the link budget and the report are ``echo``'s: by default INFO records of the
    ``torchladar`` logger (:mod:`torchladar.logs`), on stdout if no logging is configured."""
    validate(cfg)
    with console_unless_configured():
        if out_dir is None or not lock:
            return _run(cfg, out_dir, echo)
        with run_lock(out_dir):
            return _run(cfg, out_dir, echo)


LOCK = ".torchladar.lock"


class DirectoryInUse(ConfigError):
    """The run directory is locked by another live torchladar run."""


@contextlib.contextmanager
def run_lock(out_dir: Path, keep: dict[str, str] | None = None):
    """Exclusive use of a run directory: a lock file created exclusively, holding the process id.
    A second run in the same directory is refused while the first one lives (a ConfigError naming
    it); a lock left by a process that no longer exists is taken over.

    ``keep``: files of the run directory (relative path -> text: the Hydra job's ``.hydra/`` files,
    :func:`hydra_files`) that are the holder's, kept in the lock file after the process id; a run
    that is refused puts them back (:func:`restore_kept`), since Hydra rewrote them before the task
    function could see the lock, and the holder does the same before it lets go of the lock."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK
    # line 1: the process id; then, as JSON, what the holder keeps
    text = str(os.getpid()) + (f"\n{json.dumps({'keep': keep})}\n" if keep else "")
    for _ in range(2):
        if _create_with(path, text):
            break
        pid = _lock_pid(path)
        if pid and _alive(pid):
            raise DirectoryInUse(f"hydra.run.dir = {str(out_dir)!r} is in use by another torchladar run (process "
                                 f"{pid}): wait for it, or choose another directory") from None
        path.unlink(missing_ok=True)  # a stale lock: its process is gone
    else:
        raise DirectoryInUse(f"hydra.run.dir = {str(out_dir)!r}: its lock {LOCK} cannot be taken")
    try:
        yield
    finally:
        if keep:
            _put_back(out_dir, keep)  # a refused run that died before it put them back
        path.unlink(missing_ok=True)


def _create_with(path: Path, text: str) -> bool:
    """Create ``path`` holding ``text`` unless it exists (False then), atomically: the text goes to
    a file of this process's own, which is hard-linked to ``path``, so that another run never finds
    the lock empty (it would take an empty lock for a stale one). Without hard links (some network
    file systems), an exclusive create and then the write."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    try:
        os.link(tmp, path)
        return True
    except FileExistsError:
        return False
    except OSError:  # no hard links here
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            f.write(text)
        return True
    finally:
        tmp.unlink(missing_ok=True)


def _read_lock(path: Path) -> tuple[int, dict[str, str]]:
    """The lock file's process id (its first line; 0: none, or unreadable) and the files its holder
    keeps (the JSON after it, :func:`run_lock`; empty: none, or unreadable)."""
    try:
        first, _, rest = path.read_text().partition("\n")
    except OSError:
        return 0, {}
    try:
        pid = int(first.strip() or 0)
    except ValueError:
        pid = 0
    try:
        keep = json.loads(rest)["keep"] if rest.strip() else {}
    except (ValueError, KeyError, TypeError):
        keep = {}
    return pid, ({str(k): str(v) for k, v in keep.items()} if isinstance(keep, dict) else {})


def _lock_pid(path: Path) -> int:
    """The process id on the lock file's first line (0: none, or unreadable)."""
    return _read_lock(path)[0]


def hydra_files(cfg: DictConfig, hydra_cfg: Any) -> dict[str, str]:
    """The Hydra job's ``.hydra/`` files as its ``run_job`` wrote them before the task function
    (``config.yaml``, ``hydra.yaml``, ``overrides.yaml``: ``OmegaConf.to_yaml`` of the job's config,
    Hydra config and task overrides), by path relative to the run directory; none when
    ``hydra.output_subdir`` is null. Made from the job's own configs, not read back, so that a run
    started at the same moment cannot slip its files in."""
    subdir = getattr(hydra_cfg, "output_subdir", None)
    if subdir is None:
        return {}
    where = Path(str(subdir))
    return {str(where / "config.yaml"): OmegaConf.to_yaml(cfg),
            str(where / "hydra.yaml"): OmegaConf.to_yaml(HydraConfig.instance().cfg),
            str(where / "overrides.yaml"): OmegaConf.to_yaml(hydra_cfg.overrides.task)}


def restore_kept(out_dir: Path) -> None:
    """Put back the files that the run holding ``out_dir``'s lock keeps in it (:func:`run_lock`);
    nothing when there is no lock any more (its holder put them back itself) or it keeps none (a
    lock of the Python API)."""
    _put_back(out_dir, _read_lock(out_dir / LOCK)[1])


def _put_back(out_dir: Path, keep: dict[str, str]) -> None:
    """Rewrite each kept file whose text differs (atomically: a reader sees one or the other)."""
    for name, text in keep.items():
        path = out_dir / name
        try:
            if not (path.is_file() and path.read_text(encoding="utf-8") == text):
                write_text_atomic(path, text)
        except OSError:
            pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _run(cfg: DictConfig, out_dir: Path | None, echo) -> dict[str, Any]:
    budget = LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses, cfg.receiver)
    rcv = cfg.receiver  # the option's name, as system= and scene= (a user's option may keep a detector's)
    receiver = rcv.name if rcv.name == rcv.detector else f"{rcv.name} ({rcv.detector} detector)"
    echo(f"torchladar: system={cfg.system.name} scene={cfg.scene.name} receiver={receiver} fidelity={cfg.sim.fidelity}")
    results: dict[str, Any] = {"budget": budget.results()}
    if cfg.experiment.name != "none":  # a thesis experiment (torchladar/conf/experiment/), not the scene
        from torchladar.experiments import run_experiment

        # the scene's link budget is beside the point of an experiment: in results.json and the debug log
        log.debug("link budget (%s conventions):\n%s", cfg.budget.name, budget.table())
        before = set(out_dir.iterdir()) if out_dir is not None and out_dir.is_dir() else set()
        results["experiment"] = run_experiment(cfg, out_dir, echo)
        for path in sorted(set(out_dir.iterdir()) - before if out_dir is not None else []):
            if path.is_file() and not path.name.startswith("."):
                echo(f"{cfg.experiment.name}: wrote {path}")
    else:
        from torchladar.simulator import Simulator

        sim = Simulator.from_config(cfg, budget=budget)  # first: a level that refuses the scene says so at once
        echo(f"link budget ({cfg.budget.name} conventions):\n{budget.table()}")
        echo(sim.plan_text())
        partial = None if out_dir is None else out_dir / "partial"
        if partial is not None and not cfg.sim.resume:
            Checkpoints.discard(partial)  # sim.resume=false recomputes: no chunk of an earlier run is reused
        table = out_dir / PER_TRIAL if out_dir is not None and cfg.sim.per_trial_file else None
        if table is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            check_disk(per_trial_bytes(sim), out_dir)  # before any chunk is computed
        detections = out_dir / DETECTIONS if out_dir is not None else None
        outcome = sim.run(checkpoint_dir=partial, keep_checkpoints=True, per_trial_file=table,
                          detections_file=detections)
        results["simulation"] = outcome.results
        echo(outcome.report(budget))
        if out_dir is not None and cfg.sim.plots:
            from torchladar.plots import save_figures

            for path in save_figures(outcome, out_dir, sim):
                echo(f"figure: {path}")
    results["config"] = OmegaConf.to_container(cfg, resolve=True)
    results["complete"] = True
    nulled: list[str] = []
    results = finite_or_null(results, nulled)  # JSON has no infinity: a zero power's -inf dB is null
    if nulled:
        named = ", ".join(nulled[:6]) + (f" and {len(nulled) - 6} more" if len(nulled) > 6 else "")
        log.warning("results.json: %s not finite (a power that underflows to 0 is -inf dB, an overflow inf or "
                    "NaN), written as null", named)
    if out_dir is not None:
        path = out_dir / RESULTS
        write_json_atomic(path, results)
        Checkpoints.discard(out_dir / "partial")  # only once the results are safely on disk
        echo(f"results: {path}")
    return results


RESULTS = "results.json"
ERROR = "error.txt"
PER_TRIAL, DETECTIONS = FILE, DETECTIONS_FILE  # the per-trial table and receiver.cfar's detections


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` so that readers see the old file or the whole new one."""
    write_text_atomic(path, json.dumps(obj, indent=2, allow_nan=False))  # json fails before anything is written


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` (UTF-8) so that readers see the old file or the whole new one: a
    temporary file beside it, synced, then renamed over it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _comparable(config: Any) -> Any:
    """A config as plain JSON data, without the keys that do not change results (``sim.resume``,
    ``sim.max_runtime_s``, ``sim.keep_spectra``, what the job returns to a sweeper)."""
    data = copy.deepcopy(json.loads(json.dumps(config, allow_nan=False)))
    if isinstance(data, dict) and isinstance(data.get("sim"), dict):
        for key in ("resume", "max_runtime_s", "keep_spectra", "objective", "objective_target"):
            data["sim"].pop(key, None)
    return data


def complete_results(cfg: DictConfig, out_dir: Path) -> Path | None:
    """``out_dir/results.json`` if it is complete and was computed from this very config, else None."""
    path = out_dir / RESULTS
    try:
        stored = json.loads(path.read_text())
        if not (isinstance(stored, dict) and stored.get("complete") is True and "config" in stored):
            return None
        same = _comparable(stored["config"]) == _comparable(OmegaConf.to_container(cfg, resolve=True))
    except (OSError, ValueError, TypeError):
        return None
    return path if same else None


@hydra.main(config_path=f"pkg://{CONF_MODULE}", config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> float | list[float] | None:
    """One job; returns its objective (``sim.objective``, :mod:`torchladar.objective`) to the sweeper."""
    hydra_cfg = HydraConfig.get()
    out_dir = Path(hydra_cfg.runtime.output_dir)
    log.debug("composed config:\n%s", OmegaConf.to_yaml(cfg))
    if cfg.sim.resume:
        done = complete_results(cfg, out_dir)
        if done is not None:
            try:  # the objective is not part of the comparison: a misspelt key is refused as in a run
                check_objective_keys(cfg.sim.objective, cfg)
            except ConfigError as err:
                _config_error(err, out_dir, hydra_cfg, record=False)
            log.info(f"skipping: complete results exist: {done}")
            return objective(json.loads(done.read_text()), cfg.sim.objective, cfg.sim.objective_target)
    try:
        with run_lock(out_dir, keep=hydra_files(cfg, hydra_cfg)):
            results = _locked_job(cfg, out_dir, hydra_cfg)
        return objective(results, cfg.sim.objective, cfg.sim.objective_target)
    except DirectoryInUse as err:  # another run has the directory: leave it as that run has it
        restore_kept(out_dir)  # Hydra rewrote the holder's .hydra/ files before this job began
        print(f"torchladar: configuration error: {err}", file=sys.stderr)
        sys.exit(2)


def _locked_job(cfg: DictConfig, out_dir: Path, hydra_cfg) -> dict[str, Any]:
    # a job that runs starts clean: no stale results (of another config) or error from before, and
    # no half-written temporary file of a run that was killed (this job holds the directory's lock)
    for name in (RESULTS, ERROR, PER_TRIAL, DETECTIONS):
        (out_dir / name).unlink(missing_ok=True)
        for stale in out_dir.glob(f".{name}.*.tmp"):
            stale.unlink(missing_ok=True)
    try:
        return run(cfg, out_dir, lock=False)
    except ConfigError as err:
        _config_error(err, out_dir, hydra_cfg)
    except BaseException as err:  # noqa: BLE001 - recorded for torchladar.collect, then re-raised
        summary = (str(err).strip().splitlines() or [""])[0]
        _record_failure(out_dir, f"{type(err).__name__}: {summary}\n\n"
                        + "".join(traceback.format_exception(err)).rstrip())
        raise


def _config_error(err: ConfigError, out_dir: Path, hydra_cfg: Any, record: bool = True):
    """A job's configuration error: one line on stderr (and in ``error.txt``, ``record``); in a
    multirun it fails this job only, re-raised, else the run exits 2."""
    message = f"torchladar: configuration error: {err}"
    print(message, file=sys.stderr)
    if record:
        _record_failure(out_dir, message)
    if hydra_cfg.mode == RunMode.MULTIRUN:
        raise err  # fails this job only: the launcher runs the rest, then reports it (exit 1)
    sys.exit(2)


def _record_failure(out_dir: Path, message: str) -> None:
    """Leave ``error.txt`` (first line: the summary) in the run directory for ``torchladar.collect``."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / ERROR).write_text(message + "\n")
    except OSError:
        pass


def main() -> None:
    """Console entry point (same as ``python -m torchladar``). The overrides are checked against
    the schema first (:func:`~torchladar.validation.check_overrides`): a user error exits 2 with
    one line, no traceback."""
    try:
        check_overrides(sys.argv[1:])
    except ConfigError as err:
        print(f"torchladar: configuration error: {err}", file=sys.stderr)
        sys.exit(2)
    try:
        _hydra_main()
    except (Exception, SystemExit):  # not KeyboardInterrupt: an interrupted sweep is left to torchladar-collect
        # a multirun with a failed job ends in the sweeper's re-raise (Hydra's exit 1), and Hydra
        # then skips the callbacks' on_multirun_end: CollectSweep collects it here instead
        collect_unfinished()
        raise
