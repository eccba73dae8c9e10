# The paper's Fig 1 scene (scenarios/two_uav.yaml) with the targets' headings exchanged, so
# that their paths cross: without process noise both would be at (0, 60) at t = 20 s, halfway
# through the run. With a sensor that sees 500 m, detects with pd0 = 0.9 and reports one false
# alarm per scan (docs/model.md, 4a), the detections are unlabelled and the tracker associates
# them (7a): where the targets meet, a track may take the other target's detections, and the
# track-swap count (metrics ``track_swaps``) shows it. Everything else equals two_uav.yaml.
name: crossing_targets
description: "Two UAVs track two targets whose paths cross, seen by a sensor that misses and reports clutter"
seed: 1                    # seed of the run's numpy Generator
steps: 40                  # simulation steps
time_step: 1.0             # T [s]
gravity: 9.81              # g [m/s^2]
policy: nbo                # nbo | greedy | fixed | centralized
n_uavs: 2                  # must match the list under 'uavs'
n_targets: 2               # must match the list under 'targets'

planner:
  horizon: 6               # H [steps] (paper: 6)
  history: 1               # L [steps] (our default): exhaustive would be 3^6 = 729 NLPs/decision
  beta: 1.0                # weight of the communication cost (paper: 1, 50, 100)
  search: fast             # fast (default: local search, README "Performance") | exhaustive (exact)
  max_solves: 2            # the fast search solves at most this many NLPs per decision

uav:
  speed_min: 10.0          # Vmin [m/s]
  speed_max: 30.0          # Vmax [m/s]
  accel_max: 3.0           # |f| <= f_max [m/s^2]
  bank_max_deg: 45.0       # |phi| <= phi_max [deg]
  altitude: 100.0          # h [m]: slant range keeps R non-singular above a target
  min_separation: 25.0     # s [m]: least distance of two UAVs, in every plan (0 = off, the paper's
                           # model): ~10 wingspans of a small UAV plus two GPS errors (~5 m each);
                           # 25 m off a target at h = 100 m lengthens the slant range by only 3 %

sensor:
  range_std_frac: 0.10     # sigma_r / r (paper: 10 %)
  bearing_std: 0.0314159265  # sigma_b [rad] (paper: 0.01 pi)
  max_range: 500.0         # R_max [m]: nothing is detected farther (docs/model.md, 4a)
  detection_probability: 0.9  # pd0 within R_max - range_falloff
  clutter_rate: 1.0        # lambda: false alarms per scan, so the detections are unlabelled

target_motion:
  process_noise: 0.05      # q_tilde [m^2/s^3] of the constant-velocity model

network:
  comm_range: 1500.0       # d_c [m]: link iff distance < d_c
  alpha: 0.01              # alpha [1/m]: link cost per metre (paper: 0.01)
  no_path_cost: 10000.0    # D when no path exists [m]

prior:
  position_var: 100.0      # [m^2]: prior covariance diag(100, 100, 4, 4)
  velocity_var: 4.0        # [m^2/s^2]

uavs:                      # x, y [m]; speed [m/s]; heading_deg from +x (90 = north)
  - {x: -100.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 100.0, y: -300.0, speed: 20.0, heading_deg: 90.0}

targets:                   # x, y [m]; vx, vy [m/s] (about 4.2 m/s)
  - {x: -60.0, y: 0.0, vx: 3.0, vy: 3.0}    # left, north-east
  - {x: 60.0, y: 0.0, vx: -3.0, vy: 3.0}    # right, north-west: both at (0, 60) at t = 20 s

solver:                    # IPOPT
  max_iter: 200
  tol: 1.0e-5
  acceptable_tol: 1.0e-4
  acceptable_iter: 2        # stop after 2 iterates in a row within acceptable_tol
  print_level: 0
  hessian: exact           # exact (SX, best for few targets) | limited-memory (L-BFGS: M = 8)
