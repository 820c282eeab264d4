"""Live synthesis: eigen-motion coefficients steered while the robot walks.

- :mod:`fpca_robot.live.commands`: the command lines
  (``T_S coef=... | clip=NAME | cadence=F | stop``);
- :mod:`fpca_robot.live.blend`: the coefficient blend (a quintic ramp, continuous in
  position, velocity and acceleration);
- :mod:`fpca_robot.live.synth`: the per-cycle goal from the model at the gait phase, the
  targets made feasible by the limit QP when they are set, the pace;
- :mod:`fpca_robot.live.support`: each foot's share of the load per gait phase, from the
  synthesized cycle's kinematics (for the stabilizer);
- :mod:`fpca_robot.live.stabilize`: the balance stabilizer as the streamer's correction;
- :mod:`fpca_robot.live.session`: the session on a bus (the streamer's safe start, guard
  and stop; commands from a file and from standard input);
- :mod:`fpca_robot.live.web`: the local control page (start/stop, sliders, clips, the
  loop's state, the view);
- :mod:`fpca_robot.live.view`: the view of the robot (MuJoCo renders in a child process).
"""
