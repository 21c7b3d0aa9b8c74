# @package _global_
# Laser phase noise: the IF line shape, the residual phase variance 2*pi*linewidth*tau, and both
# receivers at 100 m, 10 km and 600 km with coherent and non-coherent integration (I/Q: beat level
# at the link budget's 600 km power; envelope: baseband level at -75 dBm, above its threshold).
#   python -m torchladar experiment=impairment_phase_noise
experiment:
  name: impairments
  impairment: phase_noise
  linewidths_hz: [0.0, 5.0e3]
  ranges_m: [100.0, 10.0e3, 600.0e3]
  trials_per_point: 128
