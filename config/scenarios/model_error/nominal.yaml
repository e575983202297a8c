# Model error 2/3: = main rig (the plant of sim_default.yaml, link masses 1.2x the nominal model).
# Overrides of sim_default.yaml for both nodes (flat parameter names): use as
#   --params-file sim_default.yaml --params-file THIS.yaml --params-file <preset>.yaml
# with the ROS nodes, or via arm2dof sweep / arm2dof study. docs/scenario.md says why.
arm2dof_sim:
  ros__parameters:
    initial.q: [-0.5, -0.5]
arm2dof_controller:
  ros__parameters:
    reference.sine.phase: [-1.5707963267948966, -1.5707963267948966]
