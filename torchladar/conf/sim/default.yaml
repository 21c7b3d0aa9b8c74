# The faithful chain of thesis section 5.3 (2 GHz stand-in carrier at 10 GS/s).
defaults:
  - schema
name: default
fidelity: passband
tolerance_db: 0.5
baseband_sample_rate_hz: 1.25e9
trials: 8
pulses: 10
seed: 0
dtype: float32
device: auto
max_memory_gb: 2.0
max_runtime_s: null
keep_spectra: null
per_trial_file: true
objective: null
objective_target: null
passband_carrier_hz: 2.0e9
passband_sample_rate_hz: 10.0e9
decimate_dechirp: true
thermal_noise: true
shot_noise: true
taps: []
plots: true
resume: true
allow_env: false
