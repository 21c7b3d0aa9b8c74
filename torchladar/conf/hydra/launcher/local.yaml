# Submitit's local executor: every job runs in its own process on this machine, the same code
# path as hydra/launcher=slurm (handy to check a Slurm sweep before submitting it).
#
#   python -m torchladar -m hydra/launcher=local sim.fidelity=budget system.lo_power_w=1e-4,1e-3
#
# For plain parallelism on one machine hydra/launcher=joblib is lighter.
defaults:
  - submitit_local

# CPU cores per job
cpus_per_task: 2
# GPUs per job (submitit sets CUDA_VISIBLE_DEVICES); 0: CPU only
gpus_per_node: 0
# wall-clock limit of each job in minutes
timeout_min: 60
# logs and pickled jobs of submitit, inside the sweep directory
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
