# @package _global_
# The ADC after LPF2 (docs/physics.md, section 7): the output SNR against the ADC's bits at a fixed
# full scale (adc_loading times the rms at the ADC), and against the full scale at receiver.adc_bits,
# the simulated level (same noise with and without the ADC) beside the budget's closed form
# (torchladar/experiments/adc.py). The section-5.3 parameters and the link-budget power, I/Q receiver.
#   python -m torchladar experiment=adc
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
experiment:
  name: adc
  adc_bits: [2, 3, 4, 5, 6, 8, 12]
  adc_loadings: [1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 8.0]
  adc_loading: 5.0
  trials_per_point: 64
receiver:
  adc_bits: 6  # the full-scale sweep's resolution
sim:
  fidelity: baseband
