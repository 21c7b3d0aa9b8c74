"""Collect a Hydra multirun sweep into one tidy table, with the standard plots.

``python -m torchladar.collect <sweep dir> [--out DIR] [--x KEY] [--by KEY] [--allow-missing]``
(or the console script ``torchladar-collect``)

A sweep directory (``runs/multirun/<date>/<time>/``, or whatever ``hydra.sweep.dir`` named) holds
``multirun.yaml`` and one directory per job, each with ``.hydra/overrides.yaml`` and, once the job
has finished, ``results.json``. The collector writes ``sweep.csv`` and ``sweep.parquet``: one row
per job, with

* ``job`` (Hydra's job number) and ``status``:

  - ``ok``: the job wrote a complete ``results.json``;
  - ``failed``: the job directory exists but holds no (complete) ``results.json`` -- the job
    raised, was killed, or is still running; ``error`` says which when the job left ``error.txt``;
  - ``missing``: the sweep in ``multirun.yaml`` has this job but no directory holds it (the
    launcher never started it: an aborted sweep, a lost Slurm task);
  - ``stale``: a job directory that is not part of the sweep recorded in ``multirun.yaml`` (left
    by an earlier, different sweep into the same directory); listed, but not a failure;

* one column per override key of the job (the swept keys and the fixed overrides), typed as
  Hydra parses them (``system.lo_power_w=5e-4`` is the float 0.0005, ``sim.pulses=10`` the int
  10, ``system=thesis_simulation`` a string);
* every scalar of ``results.json``, flattened with its block as prefix (``budget.snr_final_db``,
  ``simulation.output_snr_db``, ``simulation.runtime_s``, ...; a 95 % interval
  ``[lo, hi]`` becomes ``<key>.lo`` and ``<key>.hi``); lists (``simulation.stages``) and the
  ``config`` block are left out -- the override columns say what differs between jobs; a result
  named like an override key of the job (``budget.near_field`` is both a config key and a
  result) is kept as ``result.<name>``;
* ``error`` and ``dir`` (the job directory, relative to the sweep directory).

The expected jobs are the sweep's cartesian product, recomputed with Hydra's own override
parser and basic sweeper (``range(...)``, ``glob(...)``, ``choice(...)`` and ``a,b,c`` sweeps),
so a job that never ran is reported, not silently absent. Figures: for each swept key, one
figure ``sweep_<key>.png`` with the key against ``simulation.output_snr_db``,
``simulation.range_rmse_m``, ``simulation.detection_probability`` and ``simulation.runtime_s``
(for a sweep whose results hold no ``simulation`` block, ``budget.snr_final_db``,
``budget.snr_coherent_db`` and ``budget.range_accuracy_m``), one line per value of a second swept
key (``--by``), one figure per combination of any further swept keys, a log x-axis for
log-spaced values (:func:`log_spaced`), titles naming the swept keys, plain tick labels and the
detection probability on [0, 1]. The output SNR and the detection probability carry their 95 %
intervals as error bars (the SNR only the upper bar where its interval reaches SNR <= 0, i.e.
-inf dB). Under Hydra's basic launcher the jobs run one after another in one process and the
first one's run time includes the process's warm-up: it is drawn hollow, off the line. Only
``ok`` jobs are plotted (:func:`sweep_figures` returns the figures unwritten).

Every failed, missing or stale job is printed. The exit status is 3 when any job failed or is
missing (0 with ``--allow-missing``), 2 when the directory is not a sweep or pandas is not installed
(it comes with the sweep extra, ``pip install "torchladar[sweep]"``; pyarrow too, without which
``sweep.parquet`` is left out).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import numbers
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import yaml

OK, FAILED, MISSING, STALE = "ok", "failed", "missing", "stale"
EXIT_INCOMPLETE = 3
EXIT_USAGE = 2

SIM_METRICS = ["simulation.output_snr_db", "simulation.range_rmse_m",
               "simulation.detection_probability", "simulation.runtime_s"]
BUDGET_METRICS = ["budget.snr_final_db", "budget.snr_coherent_db", "budget.range_accuracy_m"]
LABELS = {
    "simulation.output_snr_db": "output SNR [dB]", "simulation.range_rmse_m": "range RMSE [m]",
    "simulation.detection_probability": "detection probability", "simulation.runtime_s": "run time [s]",
    "budget.snr_final_db": "budget final SNR [dB]", "budget.snr_coherent_db": "budget coherent SNR [dB]",
    "budget.range_accuracy_m": "budget range accuracy [m]",
}
LOG_Y = {"simulation.range_rmse_m", "budget.range_accuracy_m"}

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class SweepError(Exception):
    """The directory is not a sweep, or a requested key is not in it."""


# ------------------------------------------------------------------------------- the sweep


@dataclass
class Sweep:
    """What ``multirun.yaml`` says the sweep is: every job's overrides, and which keys vary."""

    jobs: list[list[str]] | None  # None: the sweep size is unknown
    swept: list[str] = field(default_factory=list)
    note: str = ""
    launcher: str = ""  # hydra.launcher._target_ of multirun.yaml


def _parse(strings: Sequence[str], config_loader: Any = None) -> list[Any]:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create(config_loader=config_loader).parse_overrides(list(strings))


def _column(override: Any) -> str:
    key = override.key_or_group
    return f"{key}@{override.package}" if override.package else key


def _typed(override: Any) -> Any:
    """The override's value as Hydra types it (int, float, bool, None, str); others as text."""
    if override.is_delete():
        return None
    value = override.value()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return override.get_value_element_as_str()


def _primary_config_dir(mr: Any) -> Path | None:
    """The sweep's config directory as recorded in multirun.yaml, else the package's ``torchladar/conf/``."""
    from omegaconf import OmegaConf

    for src in OmegaConf.select(mr, "hydra.runtime.config_sources", default=None) or []:
        if src.get("provider") == "main" and src.get("schema") == "file" and Path(src.get("path")).is_dir():
            return Path(src.get("path"))
    # pkg://torchladar.conf (the app's own search path), or a sweep copied from another machine
    here = Path(__file__).resolve().parent / "conf"
    return here if (here / "config.yaml").is_file() else None


def _jobs(overrides: list[Any]) -> list[list[str]]:
    """Every job's overrides, as Hydra's basic sweeper orders them: the cartesian product of the
    overrides' values (a later override of a key replaces an earlier one in its place), through
    the public override parser (``sweep_string_iterator``)."""
    values: dict[str, list[str]] = {}
    for o in overrides:
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():
                raise SweepError(f"{key}: a {o.value_type.name} sweep has no list of jobs (the basic sweeper "
                                 "runs discrete sweeps only)")
            values[key] = [f"{key}={v}" for v in o.sweep_string_iterator()]
        else:
            values[key] = [f"{key}={o.get_value_element_as_str()}"]
    return [list(job) for job in itertools.product(*values.values())]


def _split(args: list[str], config_dir: Path | None) -> tuple[list[list[str]], list[str]]:
    """The basic sweeper's jobs for ``args``: the list of every job's overrides, and the swept keys."""
    from hydra.core.override_parser.types import ValueType

    overrides = _parse(args)
    swept = [_column(o) for o in overrides if o.is_sweep_override()]
    if not any(o.value_type == ValueType.GLOB_CHOICE_SWEEP for o in overrides):
        return _jobs(overrides), swept
    # glob(...) lists a config group's options: that needs the config loader of the sweep's
    # config directory (with torchladar's schemas registered, as when the sweep ran)
    if config_dir is None:
        raise SweepError("the sweep uses glob(...) and its config directory is not available")
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from torchladar.compose import hydra_set_aside
    from torchladar.config import register_configs

    register_configs()
    with hydra_set_aside():
        with initialize_config_dir(config_dir=str(config_dir.resolve()), version_base="1.3"):
            loader = GlobalHydra.instance().config_loader()
            jobs = _jobs(_parse(args, loader))
    return jobs, swept


def read_sweep(sweep_dir: Path) -> Sweep:
    """Recompute the sweep's jobs from ``multirun.yaml`` (written by Hydra before the first job)."""
    from omegaconf import OmegaConf

    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return Sweep(None, note="no multirun.yaml: the sweep size is unknown, gaps in job numbers count as missing")
    mr = OmegaConf.load(path)
    target = str(OmegaConf.select(mr, "hydra.sweeper._target_", default=""))
    launcher = str(OmegaConf.select(mr, "hydra.launcher._target_", default="") or "")
    if not target.endswith("BasicSweeper"):
        return Sweep(None, note=f"sweeper {target or '?'} decides its jobs as it goes: the sweep size is "
                                "unknown, gaps in job numbers count as missing", launcher=launcher)
    params = OmegaConf.select(mr, "hydra.sweeper.params", default=None)
    params = OmegaConf.to_container(params, resolve=False) if params is not None else {}
    task = list(OmegaConf.select(mr, "hydra.overrides.task", default=[]) or [])
    args = [f"{k}={v}" for k, v in (params or {}).items()] + [str(t) for t in task]
    try:
        jobs, swept = _split(args, _primary_config_dir(mr))
    except Exception as err:  # noqa: BLE001 - degrade to counting the job directories
        return Sweep(None, note=f"could not expand the sweep of multirun.yaml ({err}): the sweep size is "
                                "unknown, gaps in job numbers count as missing", launcher=launcher)
    return Sweep(jobs, swept, launcher=launcher)


# -------------------------------------------------------------------------------- the jobs


def _job_dirs(sweep_dir: Path) -> Iterable[Path]:
    for ov in sorted(sweep_dir.rglob(".hydra/overrides.yaml")):
        job = ov.parent.parent
        if job != sweep_dir and ".submitit" not in job.relative_to(sweep_dir).parts:
            yield job


def _job_num(job: Path) -> int | None:
    try:
        num = yaml.load((job / ".hydra" / "hydra.yaml").read_text(), Loader=_Loader)["hydra"]["job"]["num"]
        return int(num)
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        m = re.match(r"(\d+)(?:_|$)", job.name)
        return int(m.group(1)) if m else None


def _flatten(data: dict, prefix: str, out: dict[str, Any]) -> None:
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten(value, name + ".", out)
        elif isinstance(value, (list, tuple)):
            if ("ci" in key.lower() and len(value) == 2
                    and all(v is None or isinstance(v, (int, float)) for v in value)):
                out[f"{name}.lo"], out[f"{name}.hi"] = value
        elif value is None or isinstance(value, (bool, int, float, str)):
            out[name] = value


def _results(job: Path) -> tuple[str, dict[str, Any], str]:
    """(status, flattened results, error) of one job directory."""
    path = job / "results.json"
    err_file = job / "error.txt"
    error = ""
    if err_file.is_file():
        lines = [ln.strip() for ln in err_file.read_text(errors="replace").splitlines() if ln.strip()]
        error = lines[0] if lines else "error.txt is empty"
    if not path.is_file():
        return FAILED, {}, error or "no results.json (the job failed, was killed, or is still running)"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        return FAILED, {}, f"results.json unreadable: {e}"
    if not isinstance(data, dict) or data.get("complete") is False:
        return FAILED, {}, "results.json is incomplete"
    flat: dict[str, Any] = {}
    _flatten({k: v for k, v in data.items() if k not in ("config", "complete")}, "", flat)
    return OK, flat, ""


def _override_columns(overrides: Sequence[str]) -> dict[str, Any]:
    try:
        return {_column(o): _typed(o) for o in _parse(overrides)}
    except Exception:  # noqa: BLE001 - keep the raw text rather than lose the job
        return dict(s.split("=", 1) if "=" in s else (s, None) for s in overrides)


def collect(sweep_dir: Path) -> tuple[Any, list[str], list[str]]:
    """The sweep's table (a pandas DataFrame), its swept keys, and notes to print."""
    import pandas as pd

    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise SweepError(f"{sweep_dir} is not a directory")
    sweep = read_sweep(sweep_dir)
    notes = [sweep.note] if sweep.note else []
    found: dict[int, dict[str, Any]] = {}
    rows: list[dict[str, Any]] = []
    keys: dict[str, None] = {}  # the override columns, in order of appearance

    def make_row(num: int | None, status: str, overrides: Sequence[str], flat: dict[str, Any],
                 error: str, where: str) -> dict[str, Any]:
        values = _override_columns(overrides)
        keys.update(dict.fromkeys(values))
        # a result named like an override key (budget.near_field is both) is kept as result.<name>
        flat = {(f"result.{k}" if k in values else k): v for k, v in flat.items()}
        return {"job": num, "status": status, **values, **flat, "error": error, "dir": where,
                JOB_OVERRIDES: list(overrides)}

    for job in _job_dirs(sweep_dir):
        overrides = yaml.load((job / ".hydra" / "overrides.yaml").read_text(), Loader=_Loader) or []
        overrides = [str(o) for o in overrides]
        num = _job_num(job)
        status, flat, error = _results(job)
        row = make_row(num, status, overrides, flat, error, str(job.relative_to(sweep_dir)))
        in_sweep = num is not None and (sweep.jobs is None or (num < len(sweep.jobs) and sweep.jobs[num] == overrides))
        if not in_sweep:
            row["status"], row["error"] = STALE, ("not a job of the sweep in multirun.yaml (left by an earlier "
                                                  "sweep into this directory)")
            rows.append(row)
        elif num in found and found[num]["status"] == OK:
            row["status"], row["error"] = STALE, f"a second directory for job {num}"
            rows.append(row)
        else:
            if num in found:  # keep the complete one; the other is listed as stale
                found[num]["status"], found[num]["error"] = STALE, f"a second directory for job {num}"
                rows.append(found[num])
            found[num] = row
    if not found and not rows and sweep.jobs is None:
        raise SweepError(f"{sweep_dir} holds no multirun.yaml and no job directories (.hydra/overrides.yaml)")
    expected = range(len(sweep.jobs)) if sweep.jobs is not None else range(max(found, default=-1) + 1)
    for num in expected:
        if num not in found:
            overrides = sweep.jobs[num] if sweep.jobs is not None else []
            found[num] = make_row(num, MISSING, overrides, {}, "never ran: no job directory", "")
    rows = [found[n] for n in sorted(found)] + sorted(rows, key=lambda r: (r["job"] is None, r["job"] or 0))
    exact = [r.pop(JOB_OVERRIDES) for r in rows]  # each row's overrides as written (the table types them)
    df = pd.DataFrame(rows)
    keys = [k for k in keys if k in df.columns]
    swept = sweep.swept or [c for c in keys if df[c].astype(str).nunique() > 1]
    lead = ["job", "status"] + keys
    tail = ["error", "dir"]
    metrics = sorted((c for c in df.columns if c not in lead + tail),  # stable: results.json's order
                     key=lambda c: (not c.startswith("budget."), not c.startswith("simulation.")))
    df = df[lead + metrics + tail]
    df["job"] = df["job"].astype("Int64")
    df.attrs["override_keys"] = keys
    df.attrs[JOB_OVERRIDES] = exact
    df.attrs["launcher"] = sweep.launcher
    return df, swept, notes


#: the ``attrs`` entry of a collected table holding each row's overrides exactly as the job had them
JOB_OVERRIDES = "job_overrides"


def _override_keys(df: Any) -> list[str]:
    """The override columns of a table from :func:`collect` (the columns between status and the results)."""
    return list(df.attrs.get("override_keys", []))


# ------------------------------------------------------------------------------- the files


def _parquet_safe(df: Any) -> Any:
    """Object columns of mixed types (a swept ``null,-80``, say) as text, so pyarrow can type them."""
    df = df.copy()
    for c in df.columns:
        if df[c].dtype == object:
            kinds = {type(v) for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))}
            if len(kinds) > 1:
                df[c] = [None if v is None else str(v) for v in df[c]]
    return df


def write_tables(df: Any, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "sweep.csv"]
    df.to_csv(paths[0], index=False)
    try:
        _parquet_safe(df).to_parquet(out / "sweep.parquet", index=False)
        paths.append(out / "sweep.parquet")
    except ImportError as err:
        print(f"torchladar.collect: sweep.parquet not written ({err}); pip install 'torchladar[sweep]'",
              file=sys.stderr)
    return paths


def _numeric(values: Iterable[Any]) -> bool:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return bool(vals) and all(isinstance(v, numbers.Real) and not isinstance(v, bool) and type(v).__name__ != "bool_"
                              for v in vals)


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _safe(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", s).strip("_")


def metrics_of(df: Any) -> list[str]:
    def present(cols: list[str]) -> list[str]:
        return [c for c in cols if c in df.columns and df.loc[df.status == OK, c].notna().any()]

    return present(SIM_METRICS) or present(BUDGET_METRICS)


def plot(df: Any, swept: Sequence[str], out: Path, x: str | None = None, by: str | None = None,
         title: str = "") -> list[Path]:
    """The standard figures (see the module docstring) written into ``out``; returns the files."""
    paths = []
    for name, fig in sweep_figures(df, swept, x, by, title):
        path = out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
        paths.append(path)
    return paths


def sweep_figures(df: Any, swept: Sequence[str], x: str | None = None, by: str | None = None,
                  title: str = "") -> list[tuple[str, Any]]:
    """The standard figures as ``(file name, matplotlib Figure)`` pairs, not yet written."""
    ok = df[df.status == OK]
    metrics = metrics_of(df)
    varying = [k for k in swept if k in ok.columns and ok[k].astype(str).nunique() > 1]
    for key, what in ((x, "--x"), (by, "--by")):
        if key is not None and key not in df.columns:
            raise SweepError(f"{what} {key}: not a column of the sweep (override keys: "
                             f"{', '.join(_override_keys(df)) or 'none'})")
    if not metrics or ok.empty:
        return []
    # Hydra's basic launcher runs the jobs one after another in one process: the first carries
    # the process's warm-up (imports, first calls) in its run time
    warm = int(ok.job.min()) if str(df.attrs.get("launcher", "")).endswith("BasicLauncher") else None
    figures = []
    for xk in [x] if x else varying:
        others = [k for k in varying if k != xk]
        bk = by if by and by != xk else (others[0] if others else None)
        rest = [k for k in others if k != bk]
        combos = ([dict(zip(rest, vals)) for vals in _sorted_unique(ok, rest)] if rest else [{}])
        for combo in combos:
            sub = ok
            for k, v in combo.items():
                sub = sub[sub[k].astype(str) == str(v)]
            if sub.empty:
                continue
            name = ("sweep_" + _safe(xk) + "".join(f"__{_safe(k)}={_safe(_fmt(v))}" for k, v in combo.items())
                    + ".png")
            heading = f"sweep of {xk}" + (f", one line per {bk}" if bk else "") + "".join(
                f"; {k}={_fmt(v)}" for k, v in combo.items()) + (f" ({title})" if title else "")
            figures.append((name, _figure(sub, xk, bk, metrics, heading, warm)))
    return figures


def _sorted_unique(df: Any, keys: Sequence[str]) -> list[tuple]:
    seen = {tuple(r) for r in df[list(keys)].itertuples(index=False)}
    return sorted(seen, key=lambda t: tuple((0, v) if _numeric([v]) else (1, str(v)) for v in t))


def log_spaced(values: Sequence[float]) -> bool:
    """Positive values spanning at least a decade and closer to evenly spaced in log than in
    linear terms (two values: a decade apart or more): the axis is drawn log."""
    xs = sorted(float(v) for v in values)
    if len(xs) < 2 or xs[0] <= 0 or xs[-1] / xs[0] < 10:
        return False
    if len(xs) == 2:
        return True

    def spread(steps: list[float]) -> float:
        mean = sum(steps) / len(steps)
        return math.sqrt(sum((d - mean) ** 2 for d in steps) / len(steps)) / mean

    return spread([math.log(b / a) for a, b in zip(xs, xs[1:])]) < spread([b - a for a, b in zip(xs, xs[1:])])


def _plain_ticks(axis: Any, log: bool) -> None:
    """Plain tick labels ("0.0005", "50"), never "4.58x10^1" or an offset, with the digits that tell
    close ticks apart on a linear axis ("80.1002", "80.1004"); on a log axis the minor ticks are
    labelled only where it spans less than a decade (all of them under half a decade)."""
    from matplotlib.ticker import FuncFormatter, ScalarFormatter

    def minor(v: float, _pos: Any) -> str:
        lo, hi = sorted(axis.get_view_interval())
        decades = math.log10(hi / lo) if lo > 0 else math.inf
        mantissa = round(v / 10 ** math.floor(math.log10(v) + 1e-9), 6) if v > 0 else 0
        return f"{v:.3g}" if decades < 0.5 or (decades < 1 and mantissa in (2, 5)) else ""

    if log:
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.6g}"))
        axis.set_minor_formatter(FuncFormatter(minor))
    else:
        plain = ScalarFormatter(useOffset=False)
        plain.set_scientific(False)
        axis.set_major_formatter(plain)


def _series(ax: Any, g: Any, metric: str, xv: list, label: str | None) -> None:
    y = g[metric].astype(float)
    lo, hi = f"{metric}_ci95.lo", f"{metric}_ci95.hi"
    if lo in g.columns and hi in g.columns:
        ylo, yhi = g[lo].astype(float), g[hi].astype(float)
        # no lower end: the interval reaches SNR <= 0 (-inf dB); draw the upper bar only
        has = yhi.notna() & y.notna()
        err = [(y - ylo).where(has & ylo.notna(), 0.0), (yhi - y).where(has, 0.0)]
        ax.errorbar(xv, y, yerr=err, marker="o", ms=4, capsize=3, label=label)
    else:
        ax.plot(xv, y, marker="o", ms=4, label=label)


def _figure(df: Any, xk: str, bk: str | None, metrics: list[str], heading: str, warm: int | None) -> Any:
    import numpy as np
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    numeric = _numeric(df[xk])
    xs_all = sorted(df[xk].dropna().unique(), key=lambda v: v if numeric else str(v))
    positions = None if numeric else {str(v): i for i, v in enumerate(xs_all)}
    logx = numeric and log_spaced(xs_all)
    ncols = 2 if len(metrics) > 1 else 1
    nrows = math.ceil(len(metrics) / ncols)
    fig = Figure(figsize=(5.2 * ncols, 3.8 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    groups = [(None, df)] if bk is None else [(v, df[df[bk].astype(str) == str(v)]) for (v,) in _sorted_unique(df, [bk])]
    for ax, metric in zip(axes.flat, metrics):
        name = LABELS.get(metric, metric)
        title = f"{name.split(' [')[0]} against {xk}"
        for value, g in groups:
            g = g.sort_values(xk, key=(None if numeric else (lambda s: s.astype(str))))
            label = None if bk is None else f"{bk}={_fmt(value)}"
            first = g[g.job == warm] if metric == "simulation.runtime_s" and warm is not None else g.iloc[0:0]
            g = g.drop(first.index)
            place = (lambda frame: list(frame[xk]) if numeric else [positions[str(v)] for v in frame[xk]])
            _series(ax, g, metric, place(g), label)
            if len(first):
                ax.plot(place(first), first[metric].astype(float), "o", mfc="none", color="0.4", ms=6,
                        label=f"job {warm}: includes the process's warm-up")
                title = f"{name.split(' [')[0]} against {xk} (job {warm} with warm-up: hollow)"
        if not np.isfinite(df[metric].astype(float)).any():
            ax.text(0.5, 0.5, "no job has a finite value\n(output SNR: no measurable signal)"
                    if "output_snr" in metric else "no job has a finite value", ha="center", va="center",
                    transform=ax.transAxes, fontsize=8, color="0.4")
        if logx:
            ax.set_xscale("log")
        values = df[metric].astype(float)
        # log where the values are positive and span a decade or more (closer ones read better linear)
        logy = metric in LOG_Y and bool((values > 0).all()) and values.max() >= 10 * values.min()
        if logy:
            ax.set_yscale("log")
        if metric.endswith("detection_probability"):
            ax.set_ylim(-0.03, 1.03)
        if numeric and all(float(v).is_integer() for v in xs_all) and not logx:
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if positions is not None:
            ax.set_xticks(range(len(xs_all)), [_fmt(v) for v in xs_all], rotation=20)
        else:
            _plain_ticks(ax.xaxis, logx)
        _plain_ticks(ax.yaxis, logy)
        ax.set_title(title, fontsize=8)
        ax.set_xlabel(xk)
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(heading, fontsize=9)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------ main


def report(df: Any, sweep_dir: Path, notes: Sequence[str], echo=print) -> int:
    """Print the job counts and every failed, missing or stale job; return the bad count."""
    counts = df.status.value_counts()
    n = {s: int(counts.get(s, 0)) for s in (OK, FAILED, MISSING, STALE)}
    expected = n[OK] + n[FAILED] + n[MISSING]
    echo(f"sweep {sweep_dir}: {expected} jobs: {n[OK]} ok, {n[FAILED]} failed, {n[MISSING]} missing"
         + (f" (+{n[STALE]} stale job directories)" if n[STALE] else ""))
    for note in notes:
        echo(f"  note: {note}")
    keys, exact = _override_keys(df), df.attrs.get(JOB_OVERRIDES)
    for index, row in df[df.status != OK].iterrows():
        # the job's overrides exactly as it ran them (a NaN value too), else the table's typed columns
        what = " ".join(exact[index]) if exact is not None and index < len(exact) else \
            " ".join(f"{k}={_fmt(row[k])}" for k in keys if k in row and _present(row[k]))
        job = row["job"] if _present(row["job"]) else "?"
        echo(f"  {row['status']:<7} job {job}: {what}" + (f"  [{row['dir']}]" if row["dir"] else "")
             + (f"\n          {row['error']}" if row["error"] else ""))
    return n[FAILED] + n[MISSING]


def _present(v: Any) -> bool:
    import pandas as pd

    try:
        return not bool(pd.isna(v))
    except (TypeError, ValueError):  # a list-like value
        return True


def collect_and_write(sweep_dir: Path, out: Path | None = None, x: str | None = None, by: str | None = None,
                      plots: bool = True, echo=print) -> tuple[int, list[Path]]:
    """Collect ``sweep_dir``, report its jobs (``echo``), write the tables (and figures) into
    ``out`` (default: the sweep directory); return the failed and missing count and the paths."""
    sweep_dir = Path(sweep_dir)
    df, swept, notes = collect(sweep_dir)
    out = Path(out) if out is not None else sweep_dir
    bad = report(df, sweep_dir, notes, echo=echo)
    paths = write_tables(df, out)
    if plots:
        paths += plot(df, swept, out, x=x, by=by)
    return bad, paths


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="torchladar-collect", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep_dir", type=Path, help="the sweep directory (hydra.sweep.dir), with multirun.yaml")
    p.add_argument("--out", type=Path, default=None, help="where sweep.csv, sweep.parquet and the figures "
                   "go (default: the sweep directory)")
    p.add_argument("--x", default=None, help="plot only this key on the x axis (default: every swept key)")
    p.add_argument("--by", default=None, help="one line per value of this key (default: the next swept key)")
    p.add_argument("--allow-missing", action="store_true", help="exit 0 even if jobs failed or are missing")
    p.add_argument("--no-plots", action="store_true", help="write the tables only")
    args = p.parse_args(argv)
    try:
        import pandas  # noqa: F401, PLC0415 - the sweep extra
    except ModuleNotFoundError as err:
        print(f"torchladar-collect: {err.name or 'pandas'} is not installed; the collector needs the sweep extra: "
              'pip install "torchladar[sweep]"', file=sys.stderr)
        return EXIT_USAGE
    try:
        bad, paths = collect_and_write(args.sweep_dir, args.out, args.x, args.by, not args.no_plots)
    except SweepError as err:
        print(f"torchladar-collect: {err}", file=sys.stderr)
        return EXIT_USAGE
    for path in paths:
        print(f"wrote {path}")
    if bad and not args.allow_missing:
        print(f"torchladar-collect: {bad} job(s) failed or missing (exit {EXIT_INCOMPLETE}; "
              "--allow-missing to accept)", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def cli() -> None:
    sys.exit(main())


if __name__ == "__main__":
    cli()
