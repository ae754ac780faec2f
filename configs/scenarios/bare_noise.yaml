# Vision lost (issue 11): the hills, textured for the first 30 m, then a uniform grey seen through a camera with 10 % noise: pure sensor noise.
# The companion must hold its altitude, hand the vehicle back and say the vision was lost;
# never climb away (the ceiling), never crash.
name: bare_noise
seed: 0                  # varies the terrain phase, the texture phase, the start position and the sensor noise
duration_s: 60.0         # flight time in seconds, calibration included
start_agl_m: 0.75        # initial height above ground (v/h = 3 / 0.75 rad/s = 229 deg/s)
start_x_m: 0.0           # nominal start along the track
start_jitter_m: 0.5      # the seed moves the start by up to this much either way
crash_agl_m: 0.02        # at or below this height above ground the run ends as crashed
setpoint_rate_hz: 50.0   # setpoints per second from the companion (at most one per frame)
physics_rate_hz: 1000.0  # JSBSim's fixed step
frame_latency_s: 0.0     # exposure to delivery of a frame
frame_jitter_s: 0.0      # ... plus up to this much more, seeded
model: ../avdm.yaml      # the AVDM config (relative to this file); the camera below sets its pitch and rate

vehicle:                            # a small quadrotor, a rigid body in JSBSim (configs/aircraft/quad)
  mass_kg: 1.0
  ixx_kg_m2: 0.01                   # inertia about body x (roll), y (pitch), z (yaw)
  iyy_kg_m2: 0.01
  izz_kg_m2: 0.02
  hover_thrust: 0.5                 # normalised thrust holding the weight: max thrust = m g / 0.5 = 19.6 N
  rotor_time_constant_s: 0.02       # first-order lag of the rotors' thrust and moments
  max_roll_moment_n_m: 0.5
  max_pitch_moment_n_m: 0.5
  max_yaw_moment_n_m: 0.1
  drag_horizontal_n_per_m_s: 0.3    # linear drag on the air-relative velocity: ~5 deg of pitch at 3 m/s
  drag_vertical_n_per_m_s: 0.1      # linear vertical drag k (Table 1)
  gravity_m_s2: 9.81                # g (Table 1)
  dt_s: 0.001                       # = 1 / physics_rate_hz

autopilot:                          # PX4's multicopter cascade (sim_bridge/flight_control.py), PX4's defaults
  rate_hz: 250.0                    # the controller's loop rate
  mpc_xy_vel_p_acc: 1.8             # MPC_XY_VEL_P_ACC (PX4 default)
  mpc_z_vel_p_acc: 4.0              # MPC_Z_VEL_P_ACC (PX4 default)
  mpc_tiltmax_air_deg: 45.0         # MPC_TILTMAX_AIR (PX4 default)

wind:                               # the air (m/s, NED: where it blows to); none here
  north_m_s: 0.0
  east_m_s: 0.0
  turbulence: none

terrain:
  kind: hills               # flat | hills | mountain | file
  lead_in_m: 12.0           # flat ground first: OFFBOARD, then the controller calibrates over it
  amplitude_m: 0.2          # half of peak-to-peak: 0.4 m peak to peak (>= half the start height)
  wavelength_m: 11.0        # 14.7 start heights (<= 15)
  length_m: 400.0           # how far the profile reaches

texture:
  kind: image               # a map seen from above (tools/make_bare_textures.py): 30 m of the hills' grating, then bare
  file: ../textures/bare_uniform.png
  size_m: [200.0, 2.1]      # ground extent of the picture (along the track, across)
  origin_m: [0.0, -1.05]    # the picture's bottom edge at the start, centred on the track (not seeded)

camera:
  rows: 66                  # the authors' ventral eye: 66 x 60 ommatidia
  cols: 60
  projection: equiangular   # constant degrees per pixel (equiangular) or pinhole
  pixel_pitch_deg: 2.0      # degrees between neighbouring pixels
  frame_rate_hz: 200.0      # frames per second
  mount: body               # fixed to the body: it pitches and rolls with the vehicle (gimbal: held level)
  tilt_deg: 0.0             # optical axis tilted forward from straight down
  acceptance_deg: null      # acceptance angle FWHM; null: the pixel pitch
  supersample: 3            # samples per pixel per axis for the acceptance function
  noise_std: 0.1           # sensor noise, intensity units

controller:
  law: climb-rate                    # climb-rate (default) or thrust (the paper's law)
  climb_gain_m_s_per_deg_s: 0.05     # K: climb rate per deg/s of error
  derivative_time_s: 0.1             # T_d: lead from the error's rate
  max_climb_m_s: 1.5
  max_descent_m_s: 1.5               # = the climb's: unequal limits turn the estimate's noise into flying high
  rho_n_per_deg_s: 0.04              # thrust law: newtons per deg/s (Table 1)
  hold_s: 0.5                        # invalid estimates hold the altitude (never the last command): 'holding', then 'level'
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

companion:
  detector: avdm-cal        # the model's calibrated decoder (avdm: the paper's eq 9)
  roi_rows: 30              # central rows fed to the model (60 deg along track); null: all 66
  roi_cols: null            # central columns; null: all
  cruise_m_s: 3.0           # ground speed along the course: the companion flies it (from a hover)
  course_deg: null          # null: the heading when it takes over (north, along the track)
  derotation: true          # remove the vehicle's own pitch rate from the estimate (body-fixed camera)
