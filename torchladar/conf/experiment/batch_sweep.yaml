# @package _global_
# A grid swept inside one job as per-trial parameters (see torchladar/experiments/batch_sweep.py).
# Override the grid: experiment.batch.lo_power_w=[1e-4,1e-3] experiment.batch.nep_w_rthz=[]
# (the grid is the cartesian product of the non-empty lists; keys: input_power_dbm, lo_power_w,
# nep_w_rthz, modulation_index)
experiment:
  name: batch_sweep
  trials_per_point: 32
  batch:
    lo_power_w: [5.0e-5, 5.0e-4, 5.0e-3]
    nep_w_rthz: [2.4e-12, 2.4e-11]
sim:
  pulses: 1
