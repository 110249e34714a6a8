# The practical's gains study: the Siegwart posture controller v = k_rho rho,
# omega = k_alpha alpha + k_beta beta with three sets of gains (python -m navigation.gains).
# Stability (Siegwart & Nourbakhsh, section 3.6.2): local if k_rho > 0, k_beta < 0 and
# k_alpha - k_rho > 0; strong (alpha never leaves its interval, so the robot never changes its
# driving direction) if also k_alpha + 5/3 k_beta - 2/pi k_rho > 0.
goal: {x: 0.0, y: 0.0, yaw_deg: 0.0}
starts:
  ring: {n: 16, radius_m: 1.0, yaw_deg: 0.0}      # the book's figure: all facing +x
  random: {n: 48, seed: 0, min_m: 1.0, max_m: 3.0}  # random positions and headings
controller: {v_max_m_s: 0.5, omega_max_rad_s: 1.5, tol_rho_m: 0.01, tol_theta_deg: 1.0}
duration_s: 30.0
dt_s: 0.05
cases:
  - name: A
    description: the book's gains; every condition holds (strong margin 3.59)
    gains: {k_rho: 3.0, k_alpha: 8.0, k_beta: -1.5}
  - name: B
    description: locally stable, the strong condition violated (margin -0.41)
    gains: {k_rho: 3.0, k_alpha: 4.0, k_beta: -1.5}
  - name: C
    description: unstable, k_beta > 0
    gains: {k_rho: 3.0, k_alpha: 8.0, k_beta: 1.5, allow_unstable: true}
  - name: C'
    description: unstable, k_alpha < k_rho
    gains: {k_rho: 3.0, k_alpha: 2.0, k_beta: -1.5, allow_unstable: true}
