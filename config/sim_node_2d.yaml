# sim_node, the 2D scene of paper section 3.1 (triangle, square, star, circle), lock-step.
# The planar probe's "joints" are its x and y position.
sim_node:
  ros__parameters:
    dims: 2                                     # 2: planar probe, 3: antenna
    head: single                                # single: one antenna; pair (3D): a head of two, on left/ and right/
    shafts: pass_through                        # head pair: pass_through (counted, studies) or obstacles (a real head's)
    shape: random                               # object
    seed: -1                                    # scene randomisation
    dt: 0.02                                    # control period = sim step [s]
    mode: lockstep                              # lockstep: step k+1 waits for the command of step k
    joint_names: [x, y]                         # the two joints
    command_timeout: 0.5                        # realtime: a command older than this is replaced by zero velocity [s]
    wait_for_subscribers: [antenna/contact]     # topics that must have a subscriber before step 0 is published
    max_steps: 0                                # stop stepping after this many steps
    lockstep_timeout: 2.0                       # lockstep: warn when no command has come for this long; re-send the frame to a new contact subscriber [s]
    frame_id: antenna_base                      # frame of the object marker
    commander: ''                               # the node whose joint commands are taken; empty: the first that answers
