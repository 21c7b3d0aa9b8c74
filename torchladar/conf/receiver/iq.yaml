# A linear I/Q receiver (the thesis's proposed future work): the IF band is demodulated to its
# complex envelope and dechirped with the complex reference chirp; no rectifier.
defaults:
  - schema
name: iq
detector: iq
estimator: candan
detection_pfa: 1.0e-4
