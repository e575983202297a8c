# The main rig: Hall sensors, reference starting at rest on the trajectory.
# Overrides of sim_default.yaml for both nodes (flat parameter names): use as
#   --params-file sim_default.yaml --params-file THIS.yaml --params-file <preset>.yaml
# with the ROS nodes, or via arm2dof sweep / arm2dof study. docs/scenario.md says why.
# q_d = 0.5 sin(2 pi 0.25 t - pi/2): q_d(0) = -0.5 rad and q_d'(0) = 0, the arm at rest there.
arm2dof_sim:
  ros__parameters:
    initial.q: [-0.5, -0.5]
arm2dof_controller:
  ros__parameters:
    reference.sine.phase: [-1.5707963267948966, -1.5707963267948966]
