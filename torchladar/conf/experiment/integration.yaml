# @package _global_
# Thesis table 5-5 (section 5.4): output SNR for 1, 10 and 100 coherent integrations at
# -93.01 dBm (section-5.3 parameters: system=thesis_simulation), simulated for both receivers.
# A second power (-80 dBm) shows the envelope receiver's 10 dB/decade where it has a signal.
# Baseband fidelity (the complex envelope at 1.25 GS/s; see docs/reproduction.md for its check
# against passband); 32 trials per point (about 2 minutes on 2 cores).
defaults:
  - override /system: thesis_simulation
experiment:
  name: integration
  receivers: [envelope, iq]
  input_powers_dbm: [-93.01, -80.0]
  pulses_list: [1, 10, 100]
  trials_per_point: 32
sim:
  fidelity: baseband
