# Robustness: a disturbance beyond Gamma M (sines of 7.5 / 3.5 N m, 1.2 Gamma M_jj), main rig.
# Overrides of sim_default.yaml for both nodes (flat parameter names): use as
#   --params-file sim_default.yaml --params-file THIS.yaml --params-file <preset>.yaml
# with the ROS nodes, or via arm2dof sweep / arm2dof study. docs/scenario.md says why.
# Gamma M_jj of the true plant at q2 = 0: 10 x 0.629 = 6.29 N m and 10 x 0.293 = 2.93 N m.
arm2dof_sim:
  ros__parameters:
    initial.q: [-0.5, -0.5]
    disturbance.sine_amplitude: [7.5, 3.5]
arm2dof_controller:
  ros__parameters:
    reference.sine.phase: [-1.5707963267948966, -1.5707963267948966]
