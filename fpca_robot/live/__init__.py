"""Live synthesis: eigen-motion coefficients steered while the robot walks.

- :mod:`fpca_robot.live.commands`: the command lines (``T_S coef=... | clip=NAME | stop``);
- :mod:`fpca_robot.live.blend`: the coefficient blend (a quintic ramp, continuous in
  position, velocity and acceleration);
- :mod:`fpca_robot.live.synth`: the per-cycle goal from the model at the gait phase, the
  targets made feasible by the limit QP when they are set;
- :mod:`fpca_robot.live.session`: the session on a bus (the streamer's safe start, guard
  and stop; commands from a file and from standard input);
- :mod:`fpca_robot.live.web`: the local control page (sliders, clips, stop, the loop's state).
"""
