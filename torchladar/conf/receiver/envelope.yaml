# The thesis's receiver: up-conversion to 3.6 GHz and a linear (rectifying) envelope detector.
defaults:
  - schema
name: envelope
detector: envelope
estimator: candan
detection_pfa: 1.0e-4
