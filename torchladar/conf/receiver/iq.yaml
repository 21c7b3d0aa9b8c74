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
adc_bits: null  # an ADC after LPF2 (docs/physics.md, section 7); null: ideal, no ADC
adc_full_scale_a: 1.0e-06  # its full scale FS [A] (only used with adc_bits)
adc_rate_hz: null  # its rate; null: the beat rate (2K+2)/T (only used with adc_bits)
window: rect  # the range window (docs/conventions.md, "Range windows"): rect | hann | hamming | blackman_harris | taylor
taylor_nbar: 4  # taylor: nbar (only used with window: taylor)
taylor_sll_db: 30.0  # taylor: the sidelobe level [dB] (only used with window: taylor)
