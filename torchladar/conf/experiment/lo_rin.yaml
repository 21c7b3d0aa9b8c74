# @package _global_
# Beyond thesis figure 5-5: the LO's relative intensity noise (RIN) against LO power, with one
# photodiode and with a balanced pair (docs/physics.md, section 5). Closed-form photodiode CNR on
# 1 uW .. 1 W, and at each of lo_powers_w the budget level's output SNR beside the simulated
# level's (the I/Q receiver, one pulse, trials_per_point trials). Section-5.3 parameters otherwise.
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
experiment:
  name: lo_rin
  input_powers_dbm: [-70.0]
  lo_powers_w: [1.0e-5, 1.0e-4, 1.0e-3, 3.0e-3, 1.0e-2, 3.0e-2, 1.0e-1]
  trials_per_point: 64
system:
  lo_rin_db_hz: -155.0  # a good solid-state laser at the IF (typical: -150 to -165 dB/Hz)
receiver:
  cmrr_db: 25.0  # the balanced pair's common-mode rejection
sim:
  fidelity: baseband
  pulses: 1
