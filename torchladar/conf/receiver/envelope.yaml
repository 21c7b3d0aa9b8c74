# The thesis's receiver: up-conversion to 3.6 GHz and a linear (rectifying) envelope detector.
defaults:
  - schema
name: envelope
detector: envelope
balanced: false  # one photodiode, as the thesis; true: a balanced pair (docs/physics.md, section 5)
cmrr_db: 25.0  # the balanced pair's common-mode rejection [dB]
estimator: candan
detection_pfa: 1.0e-4
