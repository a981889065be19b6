# Contour-Net, 3D simulation column of Table 1 (paper section 2.4).
# ROS params-file form: usable with `--ros-args --params-file` and read by the offline tools.
cpg_node:
  ros__parameters:
    gamma: 4.0            # Hopf convergence speed [1/s]
    mu_searching: 0.5     # amplitude, searching mode
    mu_sampling: 0.1      # amplitude, sampling mode
    omega_searching: 1.0  # angular frequency, searching mode [rad/s]
    omega_sampling: 2.0   # angular frequency, sampling mode [rad/s]
    dt: 0.02              # forward-Euler step = control period [s]
    s1: 0.5               # velocity scale, joint 1 (alpha) [rad/s per unit]
    s2: 0.5               # velocity scale, joint 2 (beta) [rad/s per unit]
    t_sampling: 5.0       # back to searching after this long without contact [s] (not in the paper; docs/MODEL.md)
    normal_phase: false   # true: leave along the surface normal after contact (section 3.2)
    search_recovery: false  # true (beyond the paper): stride 20 deg off the surface; lost for a period -> turn about the last contact
