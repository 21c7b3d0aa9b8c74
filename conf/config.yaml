# torchladar: the default scene is the thesis's 1319 nm system (chapter 3) looking at an
# extended Lambertian target 600 km away. Every key is typed by torchladar/config.py.
defaults:
  - torchladar_schema
  - system: thesis_link_budget
  - scene: thesis_600km
  - receiver: envelope
  - sim: default
  - budget: physical
  - _self_

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
