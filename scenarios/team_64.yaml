# A generated team scene (nbo_casadi/teams.py): 64 UAVs abreast 150 m apart, 64 targets
# in a row 120 m apart ahead of them, neighbours parting; the rest is two_uav's.
name: team_64
description: "64 UAVs track 64 targets (a generated team scene)"
seed: 1                    # seed of the run's numpy Generator
steps: 20                  # simulation steps
time_step: 1.0             # T [s]
gravity: 9.81              # g [m/s^2]
policy: nbo                # nbo | greedy | fixed | centralized
n_uavs: 64                  # must match the list under 'uavs'
n_targets: 64               # must match the list under 'targets'

planner:
  horizon: 6               # H [steps] (paper: 6)
  history: 1               # L [steps] (our default): exhaustive would be 3^6 = 729 NLPs/decision
  beta: 1.0                # weight of the communication cost (paper: 1, 50, 100)
  search: fast             # fast (default: local search, README "Performance") | exhaustive (exact)
  max_solves: 2            # the fast search solves at most this many NLPs per decision
  coordination: shared     # joint (the default) is refused at this size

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

target_motion:
  process_noise: 0.05      # q_tilde [m^2/s^3] of the constant-velocity model

network:
  comm_range: 1500.0       # d_c [m]: link iff distance < d_c
  alpha: 0.01              # alpha [1/m]: link cost per metre (paper: 0.01)
  no_path_cost: 10000.0    # D when no path exists [m]

prior:
  position_var: 100.0      # [m^2]: prior covariance diag(100, 100, 4, 4)
  velocity_var: 4.0        # [m^2/s^2]

uavs:
  - {x: -4725.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -4575.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -4425.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -4275.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -4125.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3975.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3825.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3675.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3525.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3375.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3225.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -3075.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2925.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2775.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2625.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2475.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2325.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2175.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -2025.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -1875.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -1725.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -1575.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -1425.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -1275.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -1125.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -975.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -825.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -675.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -525.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -375.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -225.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: -75.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 75.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 225.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 375.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 525.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 675.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 825.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 975.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 1125.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 1275.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 1425.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 1575.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 1725.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 1875.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2025.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2175.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2325.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2475.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2625.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2775.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 2925.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3075.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3225.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3375.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3525.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3675.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3825.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 3975.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 4125.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 4275.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 4425.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 4575.0, y: -300.0, speed: 20.0, heading_deg: 90.0}
  - {x: 4725.0, y: -300.0, speed: 20.0, heading_deg: 90.0}

targets:
  - {x: -3780.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -3660.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -3540.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -3420.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -3300.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -3180.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -3060.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -2940.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -2820.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -2700.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -2580.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -2460.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -2340.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -2220.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -2100.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -1980.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -1860.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -1740.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -1620.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -1500.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -1380.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -1260.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -1140.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -1020.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -900.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -780.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -660.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -540.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -420.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -300.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: -180.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: -60.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 60.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 180.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 300.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 420.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 540.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 660.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 780.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 900.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 1020.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 1140.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 1260.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 1380.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 1500.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 1620.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 1740.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 1860.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 1980.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 2100.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 2220.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 2340.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 2460.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 2580.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 2700.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 2820.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 2940.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 3060.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 3180.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 3300.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 3420.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 3540.0, y: 0.0, vx: 3.0, vy: 3.0}
  - {x: 3660.0, y: 0.0, vx: -3.0, vy: 3.0}
  - {x: 3780.0, y: 0.0, vx: 3.0, vy: 3.0}

solver:                    # IPOPT
  max_iter: 200
  tol: 1.0e-5
  acceptable_tol: 1.0e-4
  acceptable_iter: 2        # stop after 2 iterates in a row within acceptable_tol
  print_level: 0
  hessian: exact           # exact (SX, best for few targets) | limited-memory (L-BFGS: M = 8)
