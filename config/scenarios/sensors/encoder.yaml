# Sensors 2/3: high-resolution encoder (16384 counts per motor turn), no velocity filter.
# Overrides of sim_default.yaml for both nodes (flat parameter names): use as
#   --params-file sim_default.yaml --params-file THIS.yaml --params-file <preset>.yaml
# with the ROS nodes, or via arm2dof sweep / arm2dof study. docs/scenario.md says why.
# 2048 x 8 = 16384 states per motor revolution (a 4096-line quadrature encoder): 3.8 urad
# at the joint, a 1 ms difference resolves 3.8 mrad/s, so the velocity is not filtered.
arm2dof_sim:
  ros__parameters:
    initial.q: [-0.5, -0.5]
    sensors.hall_states: 2048
    sensors.filter_velocity: false
arm2dof_controller:
  ros__parameters:
    reference.sine.phase: [-1.5707963267948966, -1.5707963267948966]
