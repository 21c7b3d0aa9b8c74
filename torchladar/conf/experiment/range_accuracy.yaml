# @package _global_
# Range RMSE against output SNR for each estimator (candan, parabolic, quinn, zoom), with the
# Cramer-Rao bound and the thesis's eq. 3-1 on the same plot, and the threshold region where
# outliers take over. Section-5.3 parameters (system=thesis_simulation), one pulse, baseband
# fidelity; random sub-bin target offsets; 160 trials per point.
#   iq: output SNR from -5 to 35 dB in 2.5 dB steps (experiment.snrs_db);
#   envelope: input power from -84 to -56 dBm in 2 dB steps (experiment.input_powers_dbm).
defaults:
  - override /system: thesis_simulation
experiment:
  name: range_accuracy
  receivers: [iq, envelope]
  estimators: [candan, parabolic, quinn, zoom]
  snrs_db: [-5.0, -2.5, 0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0]
  input_powers_dbm: [-84.0, -82.0, -80.0, -78.0, -76.0, -74.0, -72.0, -70.0, -68.0, -66.0, -64.0, -62.0, -60.0, -58.0, -56.0]
  trials_per_point: 160
sim:
  fidelity: baseband
  pulses: 1
  max_memory_gb: 0.25  # per-trial scenes use ~2.5x the chunk estimate; smaller chunks also run faster here
