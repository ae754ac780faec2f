# The paper preset: Table 1 exactly, tau = 0.08 s and the paper's (a, b) = (48.84, 1).
# Kept to show why it is not the default: at 200 frames/s the 16-frame delay spans more than
# half a temporal period of most gratings, so the response oscillates with omega (see MODEL-NOTES).
# The eye (the authors' ventral camera: 66 x 60 ommatidia, 2 deg apart, 200 frames/s)
rows: 66  # ommatidia along the motion axis (image rows; the scene moves top to bottom)
cols: 60  # ommatidia across the motion axis
pixel_pitch_deg: 2  # phi (Table 1): degrees between neighbouring ommatidia
frame_rate_hz: 200  # frames per second fed to the model

# Motion layer (Table 1)
tau_s: 0.08  # correlator delay, seconds (whole frames; 1 frame here, the paper's 0.08 s fails)
alpha: 0.25  # balance of the HR-balanced detector (Zanker 1999), dimensionless
persistence_steps: 10  # m: frames the persistence of luminance change lasts (eq 3)
persistence_mu: 1  # mu of p_i = 1 / (1 + exp(mu i)) (eq 4)
window_s: 0.05  # response and texture averaged over this window, seconds

# Validity
min_contrast: 0.02  # Michelson contrast below which the estimate is invalid
timestamp_tolerance: 0.5  # fraction of a frame interval a timestamp may be off

# Decoding layer
decoder:
  kind: paper  # paper (eq 9) or calibrated (this project's; see avdm_uav/model/decoder.py)
  a: 48.84  # eq 9 scale: deg/s per (deg^b sqrt(response)); the paper's Matlab value is 48.84
  b: 1  # eq 9 exponent of the spatial period; the paper's value is 1
  direction_deadband: 0.01  # calibrated: |direction index| below this counts as preferred
  fitted_pixel_pitch_deg: null  # the eye the fit holds for (null: not fitted)
  fitted_frame_rate_hz: null
  fitted_tau_s: null
  fitted_by: null  # the command that produced the fit
  table: null  # the calibrated decoder's table; run `avdm-uav fit` to make one
