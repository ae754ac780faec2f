# The companion on a real (or simulated) drone: `avdm-uav fly --config configs/companion.yaml`.
# Every key is checked when the file loads; units are in the names.
model: avdm.yaml            # the AVDM config (relative to this file); its decoder must be fitted for this camera
setpoint_rate_hz: 20.0      # setpoints per second to the autopilot (at most one per frame)

camera:                     # the downward camera, image top pointing forward
  rows: 66                  # image rows (along the flight direction)
  cols: 60                  # image columns
  pixel_pitch_deg: 2.0      # degrees between neighbouring pixels (the model's phi comes from here)
  frame_rate_hz: 200.0      # frames per second (the model's delay of one frame comes from here)
  mount: body               # body: fixed to the airframe, it rotates with it (rotation is removed); gimbal: held level
  tilt_deg: 0.0             # optical axis tilted forward from straight down

companion:
  detector: avdm-cal        # the calibrated decoder (avdm: the paper's eq 9)
  roi_rows: 30              # central rows fed to the model (60 deg along track); null: all
  roi_cols: null            # central columns; null: all
  cruise_m_s: 3.0           # ground speed flown along the course (a real autopilot stops without one)
  course_deg: null          # degrees from north; null: the heading when the companion takes over
  crab_deg: 0.0             # heading minus course (climb-rate law): 0 flies nose first, the image top along the track
  derotation: true          # remove the vehicle's rotation (ATTITUDE body rates) from the estimate
  camera_latency_s: 0.0     # frame timestamp minus exposure time (0: the frames carry their exposure time)
  cruise_steps: []          # a speed programme: [[seconds after take-over, speed m/s], ...]
  takeoff_height_m: 0.75    # taken over on the ground (fly --arm): climb this high, hover until steady, then cruise
  takeoff_climb_m_s: 0.5    # ... at this rate
  optical_flow: off         # px4 | ardupilot | off: also act as the autopilot's optical-flow sensor (docs/FLOW-SENSOR.md)
  optical_flow_rate_hz: null  # flow messages per second (null: one per frame)

confidence:                 # is there texture to fly by? (docs/SAFETY.md): else the estimate is invalid
  enabled: true
  min_snr: 1.0              # texture and its motion along the track, each against the sensor's noise
  noise_floor: 0.0078       # the sensor's noise std at least, fraction of full scale (2 grey levels)
  min_texture: 0.01         # texture amplitude below this (fraction of full scale) is no texture
  smoothing_s: 0.05         # time constant of the energies' smoothing
  motion_lag_s: 0.025       # the motion test compares frames this far apart (at least one frame)
  max_shift_px: 10          # ... over translations of up to this many pixels
  full_ratio: 4.0           # the estimate's confidence: 0 at the thresholds, 1 at this many times them (log scale)

supervisor:                 # what the vehicle is told when things go wrong (docs/SAFETY.md)
  frame_timeout_s: 0.5      # no frame this long: brake to a hover at this altitude
  vision_lost_s: 2.0        # no frame, or no usable estimate, this long: hand back (Hold / Loiter) and stop streaming
  max_altitude_above_start_m: null  # never above this over the take-over altitude; null: 3 calibration heights above the ground
  blind_climb: true         # blind while following: keep clear of the ground as it may be rising (never descend)
  ground_rise_tau_s: 0.25   # the ground's rise: a line fitted to altitude - v / omega over this long
  ground_roughness_tau_s: 3.0  # ... and its RMS over this long (how hilly the ground has been)
  blind_rise_sigmas: 2.0    # blind climb = max(rise, 0) + this x RMS ...
  blind_climb_max_m_s: 0.8  # ... at most this fast ...
  blind_climb_max_heights: 1.0  # ... and at most this many calibration heights per blind stretch
  blind_clearance_heights: 0.5  # ... once the ground, risen so since last seen, would be nearer than this many calibration heights
  calibrate_on_rise: true   # calibrating (level flight): ground that rises under it ends the calibration on the level flight so far
  calibration_rise_heights: 0.33  # ... once it has risen this share of the height the vision read (omega 1.5x)

controller:
  law: climb-rate                    # climb-rate (PX4/ArduPilot velocity setpoints) or thrust (the paper's law)
  climb_gain_m_s_per_deg_s: 0.03     # K: climb rate per deg/s of error (lower than SITL's 0.05 at 20 Hz setpoints)
  derivative_time_s: 0.1             # T_d: lead from the error's rate
  max_climb_m_s: 1.0                 # clamp up
  max_descent_m_s: 1.0               # clamp down; = the climb's: unequal clamps turn the estimate's noise into flying high
                                     # (this controller over snow_mountain, tools/companion_limits.py, held-out seeds 100-109:
                                     # agl_cal_dev_p95 median 0.404 with 0.7, 0.343 with 1.0; lowest AGL 0.24 -> 0.27 m).
                                     # PX4 clips it to MPC_Z_VEL_MAX_DN (1.0 on older PX4s): the launcher reads it and says so.
  rho_n_per_deg_s: 0.04              # thrust law: newtons per deg/s (Table 1)
  thrust_derivative_n_per_deg_s2: 0.02  # thrust law: damping from the estimate's rate (0: the paper's law)
  mass_kg: 1.0                       # the vehicle's mass (thrust law)
  gravity_m_s2: 9.81
  hover_thrust: 0.5                  # normalised thrust that holds the weight (PX4 MPC_THR_HOVER)
  hold_s: 0.5                        # invalid estimates hold the altitude (never the last command): 'holding', then 'level'
  min_confidence: 0.1                # a valid estimate less sure than this is held as invalid ('low-confidence')
  calibration:
    settle_s: 0.4                    # level flight before averaging
    window_s: 0.5                    # omega_set = mean over this window
    min_valid_fraction: 0.5
    max_s: 5.0
  kalman:
    enabled: true
    process_noise_deg_s2: 3000.0
    measurement_std_deg_s: 8.0
    predict_ahead_s: 0.0
    confidence_floor: 0.2            # measurement noise = std / max(confidence, floor)
