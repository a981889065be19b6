# Contour-Net, 2D simulation column of Table 1 (paper section 2.2).
# ROS params-file form: usable with `--ros-args --params-file` and read by the offline tools.
cpg_node:
  ros__parameters:
    gamma: 4.0            # Hopf convergence speed [1/s]
    mu_searching: 1.0     # amplitude, searching mode
    mu_sampling: 0.2      # amplitude, sampling mode
    omega_searching: 1.0  # angular frequency, searching mode [rad/s]
    omega_sampling: 2.0   # angular frequency, sampling mode [rad/s]
    dt: 0.02              # forward-Euler step = control period [s]
    s1: 1.0               # velocity scale, joint 1 (2D: probe x)
    s2: 1.0               # velocity scale, joint 2 (2D: probe y)
    t_sampling: 5.0       # back to searching after this long without contact [s] (not in the paper; docs/MODEL.md)
    normal_phase: false   # true: leave along the surface normal after contact (section 3.2)
    search_recovery: false  # true (beyond the paper): stride 20 deg off the surface; lost for a period -> turn about the last contact
