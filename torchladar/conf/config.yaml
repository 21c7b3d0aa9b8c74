# torchladar: the default scene is the thesis's 1319 nm system (chapter 3) looking at an
# extended Lambertian target 600 km away. Every key is typed by torchladar/config.py.
defaults:
  - torchladar_schema
  - system: thesis_link_budget
  - scene: thesis_600km
  - receiver: envelope
  - sim: default
  - budget: physical
  - impairments: none
  - experiment: none
  - override hydra/job_logging: torchladar  # console: the message alone; <run dir>/app.log: with a timestamp
  - override hydra/help: torchladar  # --help: the groups, their options, examples
  - _self_

hydra:
  # at the end of a multirun, sweep.csv, sweep.parquet and the figures (torchladar.callbacks)
  callbacks:
    collect_sweep:
      _target_: torchladar.callbacks.CollectSweep
      plots: true
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  # a sweep (-m) writes one job directory per point: runs/multirun/<date>/<time>/<num>_<overrides>/
  # (hydra.sweep.dir=<dir> names it; rerunning into the same dir resumes, see docs/sweeps.md)
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # torchladar.dirname: one path component (no separator, no ..), at most 200 bytes (torchladar.config.safe_dirname)
    subdir: ${hydra.job.num}_${torchladar.dirname:${hydra.job.override_dirname}}
  job:
    chdir: false
    config:
      override_dirname:
        # keys that do not change the physics stay out of the job directory names (hydra.* and
        # hydra/launcher overrides never enter them); the <num>_ prefix keeps the names unique
        exclude_keys: [sim.plots, sim.resume, sim.taps, sim.max_memory_gb, sim.max_runtime_s, sim.keep_spectra,
                       sim.objective, sim.objective_target]
