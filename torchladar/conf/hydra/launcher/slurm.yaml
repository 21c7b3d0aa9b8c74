# Slurm through Hydra's submitit launcher (pip install hydra-submitit-launcher, or
# pip install -e ".[sweep]"): every job of a sweep is one task of a Slurm job array.
#
#   python -m torchladar -m hydra/launcher=slurm hydra.launcher.partition=gpu \
#       system.lo_power_w=5e-5,5e-4,5e-3 system.nep_w_rthz=2.4e-12,2.4e-11
#
# Each job picks its device itself (sim.device=auto: CUDA when the task sees a GPU, else CPU),
# so gpus_per_node=null runs a CPU-only sweep and gpus_per_node=1 gives every job one GPU.
# Any key of hydra_plugins.hydra_submitit_launcher.config.SlurmQueueConf can be overridden
# (qos, account, constraint, gres, mem_per_gpu, setup, additional_parameters, ...).
defaults:
  - submitit_slurm

# sbatch --partition; null: the cluster's default partition
partition: null
# GPUs per node (one job per node, tasks_per_node=1); null for a CPU-only sweep
gpus_per_node: 1
# CPU cores per job (Slurm confines the job to them)
cpus_per_task: 8
# host memory per job in GB (the passband chain's working set is bounded by sim.max_memory_gb)
mem_gb: 32
# wall-clock limit of each job in minutes (the default passband scene runs in seconds)
timeout_min: 60
# at most this many jobs of the array run at once
array_parallelism: 64
# the Slurm job name (squeue)
name: torchladar
# logs and pickled jobs of submitit, inside the sweep directory
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
