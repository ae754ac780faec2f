# Peer detectors of the grating comparison.
# Power laws fitted by: avdm-uav fit
hr:  # Hassenstein-Reichardt 1956: fully opponent, low-pass delay
  highpass_s: 0.05  # photoreceptor high-pass time constant, s
  lowpass_s: 0.01  # delay filter: first-order low-pass time constant, s
  decoder:  # omega = a * response^b, fitted on gratings
    a: 679.94
    b: 0.297036
    fitted_by: "avdm-uav fit"
hr_balanced:  # Zanker et al. 1999: pure delay, partial opponency
  highpass_s: 0.05  # photoreceptor high-pass time constant, s
  tau_s: 0.005  # pure delay, s (whole frames)
  alpha: 0.25  # balance
  decoder:  # omega = a * response^b, fitted on gratings
    a: 1217.78
    b: 0.554937
    fitted_by: "avdm-uav fit"
c_hr:  # Cope et al. 2016: ratio of two HR-balanced detectors
  highpass_s: 0.05  # photoreceptor high-pass time constant, s
  tau_fast_s: 0.005  # the short delay, s
  tau_slow_s: 0.015  # the long delay, s
  alpha: 0.25  # balance of both detectors
  decoder:  # omega = a * response^b, fitted on gratings
    a: 121.186
    b: 1.03159
    fitted_by: "avdm-uav fit"
farneback:  # OpenCV calcOpticalFlowFarneback; no fit needed (flow in px/frame -> deg/s)
  pyr_scale: 0.5  # image scale between pyramid levels
  levels: 3  # pyramid levels
  winsize: 15  # averaging window, px
  iterations: 3  # iterations per level
  poly_n: 5  # pixel neighbourhood of the polynomial expansion
  poly_sigma: 1.2  # Gaussian sigma of the expansion
  border_px: 4  # flow this close to the edge is not averaged
