"""Hydra multirun sweeps: job directories, torchladar.collect, launchers, failure reporting, resume.

The sweeps run ``python -m torchladar -m`` as a subprocess at ``sim.fidelity=budget`` (the
closed-form level) with the short 4 us pulse of conftest.SHORT and no figures: a job takes a
fraction of a second once the interpreter is up.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from omegaconf import OmegaConf

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

from torchladar import collect as tc  # noqa: E402
from torchladar.app import CONF_DIR, complete_results, compose, run  # noqa: E402

FAST = ["sim.fidelity=budget", "sim.plots=false", "system.pulse_length_s=4e-6", "system.pri_s=10e-6",
        "scene.gate_m=599990"]
#: the job directory names of FAST: Hydra sorts the keys; sim.plots is excluded
DIRNAME = ("{num}_scene.gate_m=599990,sim.fidelity=budget,sim.pulses={pulses},system.lo_power_w={lo},"
           "system.pri_s=1e-05,system.pulse_length_s=4e-06")
QUIET = {"echo": lambda *_: None}


def multirun(sweep_dir: Path, *overrides: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m torchladar -m FAST... overrides... hydra.sweep.dir=sweep_dir`` (cwd: its parent)."""
    sweep_dir.parent.mkdir(parents=True, exist_ok=True)
    return subprocess.run([sys.executable, "-m", "torchladar", "-m", *FAST, *overrides,
                           f"hydra.sweep.dir={sweep_dir}"], capture_output=True, text=True,
                          timeout=timeout, cwd=sweep_dir.parent)


def job_dirs(sweep_dir: Path) -> list[Path]:
    return sorted((p for p in sweep_dir.iterdir() if (p / ".hydra").is_dir()), key=lambda p: int(p.name.split("_")[0]))


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> Path:
    """A 2 x 2 sweep: a list sweep of the LO power and a range() sweep of the pulse count."""
    sweep = tmp_path_factory.mktemp("grid") / "sweep"
    out = multirun(sweep, "system.lo_power_w=5e-5,5e-3", "sim.pulses=range(1,11,9)")
    assert out.returncode == 0, out.stderr
    return sweep


# --------------------------------------------------------------------------- directories


def test_multirun_writes_one_readable_job_directory_per_point(grid):
    jobs = job_dirs(grid)
    assert [p.name for p in jobs] == [DIRNAME.format(num=n, pulses=p, lo=lo) for n, (lo, p) in enumerate(
        [("5e-05", 1), ("5e-05", 10), ("0.005", 1), ("0.005", 10)])]
    assert (grid / "multirun.yaml").is_file()
    for job in jobs:
        assert {"config.yaml", "hydra.yaml", "overrides.yaml"} <= {p.name for p in (job / ".hydra").iterdir()}
        results = json.loads((job / "results.json").read_text())
        assert results["complete"] is True and "budget" in results and "config" in results
        assert not list(job.glob(".results.json.*.tmp"))


# --------------------------------------------------------------------------------- collect


def test_collect_builds_a_typed_table_with_files_and_figures(grid, tmp_path):
    assert tc.main([str(grid), "--out", str(tmp_path)]) == 0
    df = pd.read_parquet(tmp_path / "sweep.parquet")
    assert list(df.job) == [0, 1, 2, 3] and set(df.status) == {"ok"}
    assert list(df.columns[:2]) == ["job", "status"]
    assert sorted(df["system.lo_power_w"].unique()) == [5e-5, 5e-3]
    assert sorted(df["sim.pulses"].unique()) == [1, 10]
    assert pd.api.types.is_float_dtype(df["system.lo_power_w"]) and pd.api.types.is_integer_dtype(df["sim.pulses"])
    for key in ["budget.snr_final_db", "budget.snr_coherent_db", "budget.range_accuracy_m",
                "simulation.output_snr_db", "simulation.runtime_s"]:
        assert pd.api.types.is_float_dtype(df[key]), key
    assert not any(c.startswith("config.") or c.endswith("stages") for c in df.columns)
    # the table is the results: 10 pulses integrate 10 dB more than 1 (eq. 3-25)
    wide = df.pivot(index="system.lo_power_w", columns="sim.pulses", values="budget.snr_final_db")
    assert (wide[10] - wide[1]).tolist() == pytest.approx([10.0, 10.0])
    csv = pd.read_csv(tmp_path / "sweep.csv")
    assert len(csv) == 4 and csv["budget.snr_final_db"].tolist() == pytest.approx(df["budget.snr_final_db"].tolist())
    for name in ["sweep_system.lo_power_w.png", "sweep_sim.pulses.png"]:
        assert (tmp_path / name).stat().st_size > 10_000, name


def test_collect_x_and_by_select_the_figure(grid, tmp_path, capsys):
    assert tc.main([str(grid), "--out", str(tmp_path), "--x", "sim.pulses", "--by", "system.lo_power_w"]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["sweep_sim.pulses.png"]
    assert tc.main([str(grid), "--out", str(tmp_path), "--x", "system.nep_w_rthz"]) == tc.EXIT_USAGE
    assert "not a column" in capsys.readouterr().err


def test_collect_without_multirun_yaml_counts_gaps_in_job_numbers_as_missing(grid, tmp_path, capsys):
    sweep = tmp_path / "copy"
    shutil.copytree(grid, sweep)
    (sweep / "multirun.yaml").unlink()
    shutil.rmtree(job_dirs(sweep)[1])
    df, swept, notes = tc.collect(sweep)
    assert list(df.status) == ["ok", "missing", "ok", "ok"] and "sweep size is unknown" in notes[0]
    assert set(swept) == {"system.lo_power_w", "sim.pulses"}
    assert tc.main([str(sweep), "--no-plots"]) == tc.EXIT_INCOMPLETE
    assert "missing job 1" in capsys.readouterr().out.replace("  ", " ")


def test_an_override_key_that_is_also_a_result_keeps_both(grid, tmp_path):
    sweep = tmp_path / "copy"
    shutil.copytree(grid, sweep)
    (sweep / "multirun.yaml").unlink()
    for job in job_dirs(sweep):  # as if budget.near_field=true had been on the command line
        ov = job / ".hydra" / "overrides.yaml"
        ov.write_text(ov.read_text() + "- budget.near_field=true\n")
    df, _, _ = tc.collect(sweep)
    assert df.attrs["override_keys"][-1] == "budget.near_field"
    assert df["budget.near_field"].tolist() == [True] * 4  # the override
    assert df["result.budget.near_field"].tolist() == [True] * 4  # the link budget's echo of it
    assert "budget.snr_final_db" in df.columns


def test_collect_expands_glob_and_choice_sweeps_with_hydra(grid, tmp_path):
    sweep = tmp_path / "copy"
    shutil.copytree(grid, sweep)
    mr = OmegaConf.load(sweep / "multirun.yaml")
    mr.hydra.overrides.task = ["system=glob(thesis_*)", "receiver.detector=choice(envelope,iq)", "sim.seed=3"]
    OmegaConf.save(mr, sweep / "multirun.yaml")
    jobs = tc.read_sweep(sweep)
    assert jobs.swept == ["system", "receiver.detector"]
    assert jobs.jobs == [[f"system={s}", f"receiver.detector={d}", "sim.seed=3"]
                         for s in ("thesis_link_budget", "thesis_simulation") for d in ("envelope", "iq")]
    df, _, _ = tc.collect(sweep)  # the old job directories are not jobs of this sweep
    assert list(df.status) == ["missing"] * 4 + ["stale"] * 4
    assert list(df.system[:4]) == ["thesis_link_budget"] * 2 + ["thesis_simulation"] * 2


def test_collect_refuses_a_directory_that_is_not_a_sweep(tmp_path, capsys):
    assert tc.main([str(tmp_path)]) == tc.EXIT_USAGE
    assert "no multirun.yaml" in capsys.readouterr().err


def test_console_script_is_declared():
    eps = {e.name: e.value for e in entry_points(group="console_scripts")}
    assert eps.get("torchladar-collect") == "torchladar.collect:cli"


# ----------------------------------------------------------------- failed and missing jobs


def test_a_failing_job_fails_alone_and_is_reported_with_the_missing_ones(tmp_path):
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "system.lo_power_w=1e-3,-1,1e-4")
    # the configuration error fails job 1 only: the launcher goes on, then Hydra exits 1
    assert out.returncode == 1
    assert "system.lo_power_w = -1.0 is invalid" in out.stderr
    jobs = job_dirs(sweep)
    assert [(j / "results.json").exists() for j in jobs] == [True, False, True]
    assert "system.lo_power_w = -1.0 is invalid" in (jobs[1] / "error.txt").read_text()
    shutil.rmtree(jobs[2])  # as if its Slurm task had been lost: the job never ran

    cli = subprocess.run([sys.executable, "-m", "torchladar.collect", str(sweep)], capture_output=True, text=True,
                         timeout=300)
    assert cli.returncode == tc.EXIT_INCOMPLETE, cli.stderr
    assert "3 jobs: 1 ok, 1 failed, 1 missing" in cli.stdout
    assert "failed  job 1" in cli.stdout and "missing job 2" in cli.stdout
    df = pd.read_csv(sweep / "sweep.csv")
    assert list(df.status) == ["ok", "failed", "missing"]
    assert df["system.lo_power_w"].tolist() == [1e-3, -1.0, 1e-4]  # the missing job's values from the sweep
    assert "system.lo_power_w = -1.0 is invalid" in df.error[1] and "never ran" in df.error[2]
    assert math.isnan(df["budget.snr_final_db"][1]) and math.isnan(df["budget.snr_final_db"][2])
    assert tc.main([str(sweep), "--allow-missing", "--no-plots"]) == 0


def test_an_aborted_sweep_reports_the_jobs_that_never_ran(tmp_path):
    # with hydra.sweeper.max_batch_size Hydra stops after the first batch that has a failure
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "hydra.sweeper.max_batch_size=2", "system.lo_power_w=1e-3,-1,1e-4,1e-5,1e-6")
    assert out.returncode == 1
    df, _, _ = tc.collect(sweep)
    assert list(df.status) == ["ok", "failed", "missing", "missing", "missing"]
    assert df["system.lo_power_w"].tolist() == [1e-3, -1.0, 1e-4, 1e-5, 1e-6]


def test_a_sweep_with_a_failed_job_is_collected_when_it_ends(tmp_path):
    """Hydra skips the callbacks' on_multirun_end when a job failed; the sweep is collected all the
    same, in process, and the exit status stays 1. The glob(...) sweep is expanded inside the
    running Hydra (its jobs counted exactly: the two that never ran are missing, not unknown)."""
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "hydra.sweeper.max_batch_size=2", "system=glob(thesis_*)", "system.lo_power_w=-1,1e-3")
    assert out.returncode == 1
    assert "Error executing job with overrides" in out.stderr
    log = out.stdout + out.stderr
    assert "4 jobs: 1 ok, 1 failed, 2 missing" in log, log
    assert "could not expand" not in log and "failed  job 0" in log
    df = pd.read_csv(sweep / "sweep.csv")
    assert list(df.status) == ["failed", "ok", "missing", "missing"] and (sweep / "sweep.parquet").is_file()
    assert list(df.system) == ["thesis_link_budget"] * 2 + ["thesis_simulation"] * 2


def test_a_glob_sweep_expands_inside_a_running_hydra_and_leaves_it_as_it_was(grid, tmp_path):
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.utils import JobRuntime

    sweep = tmp_path / "copy"
    shutil.copytree(grid, sweep)
    mr = OmegaConf.load(sweep / "multirun.yaml")
    mr.hydra.overrides.task = ["system=glob(thesis_*)", "sim.seed=3"]
    OmegaConf.save(mr, sweep / "multirun.yaml")
    with initialize_config_module(config_module="torchladar.conf", job_name="running", version_base="1.3"):
        running = GlobalHydra.instance()
        hydra = running.hydra
        jobs = tc.read_sweep(sweep)  # as CollectSweep does at the end of a multirun
        assert GlobalHydra.instance() is running and running.hydra is hydra
        assert JobRuntime.instance().get("name") == "running"
    assert not jobs.note and jobs.jobs == [[f"system={s}", "sim.seed=3"] for s in ("thesis_link_budget",
                                                                                      "thesis_simulation")]


# ---------------------------------------------------------------------------------- resume


def test_complete_results_need_the_same_config_and_the_complete_flag(tmp_path):
    cfg = compose(FAST)
    run(cfg, tmp_path, **QUIET)
    path = tmp_path / "results.json"
    assert complete_results(cfg, tmp_path) == path
    assert complete_results(compose(FAST + ["sim.resume=false"]), tmp_path) == path  # resume is not physics
    assert complete_results(compose(FAST + ["sim.pulses=3"]), tmp_path) is None
    data = json.loads(path.read_text())
    path.write_text(json.dumps({**data, "complete": False}))
    assert complete_results(cfg, tmp_path) is None
    path.write_text(json.dumps(data)[:200])  # a torn write (what the atomic write prevents)
    assert complete_results(cfg, tmp_path) is None
    assert complete_results(cfg, tmp_path / "nowhere") is None


@pytest.mark.slow
def test_rerunning_a_sweep_skips_the_complete_jobs(tmp_path):
    sweep = tmp_path / "sweep"
    sweep_args = ["system.lo_power_w=1e-3,1e-4,1e-5"]
    assert multirun(sweep, *sweep_args).returncode == 0
    jobs = job_dirs(sweep)
    (jobs[1] / "results.json").unlink()
    before = {j.name: (j / "results.json").stat().st_mtime_ns for j in (jobs[0], jobs[2])}
    again = multirun(sweep, *sweep_args)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("skipping: complete results exist") == 2
    assert f"results: {jobs[1] / 'results.json'}" in again.stdout
    assert {j.name: (j / "results.json").stat().st_mtime_ns for j in (jobs[0], jobs[2])} == before
    assert json.loads((jobs[1] / "results.json").read_text())["complete"] is True
    assert tc.main([str(sweep), "--no-plots"]) == 0


# ------------------------------------------------------------------------------- launchers


@pytest.mark.slow
def test_joblib_launcher_runs_a_glob_sweep_in_parallel(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                   "system=glob(thesis_*)", "system.lo_power_w=1e-4,1e-3")
    assert out.returncode == 0, out.stderr
    assert "Joblib.Parallel(n_jobs=2" in out.stderr + out.stdout
    df, swept, _ = tc.collect(sweep)
    assert len(df) == 4 and set(df.status) == {"ok"}
    assert swept == ["system", "system.lo_power_w"]
    assert sorted(set(df.system)) == ["thesis_link_budget", "thesis_simulation"]
    # the group option really changed the system (section 5.3: 1 A/W, modulation index 0.9)
    snr = df.pivot(index="system.lo_power_w", columns="system", values="budget.snr_coherent_db")
    assert (snr.thesis_link_budget != snr.thesis_simulation).all()


@pytest.mark.slow
def test_joblib_launcher_sweep_with_a_failed_job_is_collected(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "system.lo_power_w=-1,1e-3")
    assert out.returncode == 1
    assert "2 jobs: 1 ok, 1 failed, 0 missing" in out.stdout + out.stderr
    assert list(pd.read_csv(sweep / "sweep.csv").status) == ["failed", "ok"]


@pytest.mark.slow
def test_submitit_local_launcher_runs_a_sweep(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "hydra/launcher=local", "system.lo_power_w=1e-4,1e-3")
    assert out.returncode == 0, out.stderr
    assert (sweep / ".submitit").is_dir()
    df, _, _ = tc.collect(sweep)  # .submitit/ is not a job
    assert list(df.status) == ["ok", "ok"] and df["system.lo_power_w"].tolist() == [1e-4, 1e-3]


@pytest.mark.parametrize("launcher, target", [
    ("slurm", "SlurmLauncher"), ("local", "LocalLauncher"), ("joblib", "JoblibLauncher")])
def test_launcher_configs_compose(launcher, target):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=[f"hydra/launcher={launcher}"],
                            return_hydra_config=True)
    lc = cfg.hydra.launcher
    assert lc._target_.endswith(target)
    if launcher == "slurm":
        assert lc.partition is None and lc.gpus_per_node == 1 and lc.timeout_min == 60
        assert lc.mem_gb == 32 and lc.cpus_per_task == 8 and lc.array_parallelism == 64
        assert lc.name == "torchladar"
    if launcher != "joblib":
        assert str(lc.submitit_folder).endswith("/.submitit/%j")
    assert cfg.sim.device == "auto"  # each job picks CUDA when its node has a GPU


def test_override_dirname_leaves_out_keys_that_do_not_change_results():
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = hydra_compose(config_name="config", return_hydra_config=True)
    excluded = set(cfg.hydra.job.config.override_dirname.exclude_keys)
    assert {"sim.plots", "sim.resume", "sim.taps", "sim.max_memory_gb"} <= excluded
    assert not excluded & {"sim.trials", "sim.pulses", "sim.seed", "sim.fidelity", "sim.device"}
    assert OmegaConf.to_container(cfg.hydra.sweep)["subdir"] == \
        "${hydra.job.num}_${torchladar.dirname:${hydra.job.override_dirname}}"  # one safe path component


# ------------------------------------------------------------- names, values and resolvers


def test_a_swept_path_stays_inside_the_sweep_directory(tmp_path):
    sweep = tmp_path / "a" / "b" / "sweep"
    out = multirun(sweep, "scene.name=../../../escaped,ok")
    assert out.returncode == 0, out.stderr
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert written and all(p.parts[:3] == ("a", "b", "sweep") for p in written), written
    names = [j.name for j in job_dirs(sweep)]
    assert len(names) == 2 and not any(".." in n or "/" in n for n in names), names
    assert "scene.name=_________escaped," in names[0], names
    first = json.loads((job_dirs(sweep)[0] / "results.json").read_text())
    assert first["config"]["scene"]["name"] == "../../../escaped"  # the value itself is kept


def test_job_directory_names_are_one_bounded_path_component():
    from torchladar.config import MAX_DIRNAME_BYTES, safe_dirname

    assert safe_dirname("system.lo_power_w=5e-05,sim.pulses=10") == "system.lo_power_w=5e-05,sim.pulses=10"
    assert safe_dirname("a=x/y\\z\n") == "a=x_y_z_"
    long = [safe_dirname("scene.name=" + "x" * 300 + tail) for tail in ("1", "2")]
    assert all(len(n.encode()) <= MAX_DIRNAME_BYTES for n in long) and long[0] != long[1]


def test_a_failed_jobs_line_lists_its_exact_overrides_nan_included(tmp_path):
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "system.lo_power_w=nan,1e-3")
    assert out.returncode == 1
    cli = subprocess.run([sys.executable, "-m", "torchladar.collect", str(sweep), "--no-plots"], capture_output=True,
                         text=True)
    line = next(ln for ln in cli.stdout.splitlines() if "failed  job 0" in ln)
    assert "system.lo_power_w=nan" in line and "sim.fidelity=budget" in line, cli.stdout


def test_the_environment_reaches_results_only_when_allowed(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHLADAR_SECRET", "s3cret")
    sweep = tmp_path / "sweep"
    out = multirun(sweep, "system.name=${oc.env:TORCHLADAR_SECRET}", "sim.allow_env=false,true")
    assert out.returncode == 1  # job 0 refused, job 1 ran
    refused, allowed = job_dirs(sweep)
    assert not (refused / "results.json").exists()
    assert "sim.allow_env=true" in (refused / "error.txt").read_text()
    assert "s3cret" not in "".join(p.read_text(errors="ignore") for p in refused.rglob("*") if p.is_file())
    assert json.loads((allowed / "results.json").read_text())["config"]["system"]["name"] == "s3cret"


@pytest.mark.parametrize("args", [
    ["scene.input_power_dbm=-90,-80,-70", "receiver.detector=envelope,iq"],
    ["sim.seed=range(0,4)", "system.lo_power_w=1e-3", "scene.input_power_dbm=-90,-80", "sim.seed=1,2"],
    ["receiver=choice(envelope,iq)", "sim.trials=2"],
])
def test_the_jobs_are_those_of_hydras_basic_sweeper(args):
    """torchladar.collect expands a sweep with the public override parser; Hydra's own (private)
    BasicSweeper is the reference, in this test only."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    from torchladar.collect import _jobs, _parse

    assert _jobs(_parse(args)) == BasicSweeper.split_arguments(_parse(args), None)[0]


def test_a_sweep_figure_says_where_no_job_has_a_value_and_labels_close_ticks_apart():
    """A panel whose metric is NaN in every job (an output SNR that no job could measure) says so
    instead of staying blank; close values (a range RMSE that barely changes) get distinct ticks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    df = pd.DataFrame({"job": [0, 1, 2], "scene.input_power_dbm": [-130.0, -128.0, -126.0],
                       "simulation.output_snr_db": [float("nan")] * 3,
                       "simulation.range_rmse_m": [75.2333, 75.2318, 75.2297]})
    fig = tc._figure(df, "scene.input_power_dbm", None, ["simulation.output_snr_db", "simulation.range_rmse_m"],
                  "sweep", None)
    FigureCanvasAgg(fig).draw()  # the tick labels exist once drawn
    snr, rmse = fig.axes[:2]
    assert [t.get_text() for t in snr.texts] == ["no job has a finite value\n(output SNR: no measurable signal)"]
    assert rmse.get_yscale() == "linear"  # less than a decade: linear
    labels = [t.get_text() for t in rmse.get_yticklabels() if t.get_text()]
    assert len(labels) >= 3 and len(set(labels)) == len(labels), labels
