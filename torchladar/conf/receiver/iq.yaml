# A linear I/Q receiver (the thesis's proposed future work): the IF band is demodulated to its
# complex envelope and dechirped with the complex reference chirp; no rectifier.
defaults:
  - schema
name: iq
detector: iq
balanced: false  # one photodiode, as the thesis; true: a balanced pair (docs/physics.md, section 5)
cmrr_db: 25.0  # the balanced pair's common-mode rejection [dB]
estimator: candan
detection_pfa: 1.0e-4
