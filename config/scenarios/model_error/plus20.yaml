# Model error 3/3: plant link masses and rotor inertias x 1.2, controller model unchanged.
# Overrides of sim_default.yaml for both nodes (flat parameter names): use as
#   --params-file sim_default.yaml --params-file THIS.yaml --params-file <preset>.yaml
# with the ROS nodes, or via arm2dof sweep / arm2dof study. docs/scenario.md says why.
# sim_default.yaml's plant (m1 0.4632, m2 0.8664 kg, rotor 0.181 kg m^2) x 1.2; the nominal
# model stays m1 0.386, m2 0.722 kg, rotor 0.181 kg m^2 (link masses 1.44x, rotor 1.2x of it).
arm2dof_sim:
  ros__parameters:
    initial.q: [-0.5, -0.5]
    plant.m1: 0.55584
    plant.m2: 1.03968
    plant.rotor_inertia: [0.2172, 0.2172]
arm2dof_controller:
  ros__parameters:
    reference.sine.phase: [-1.5707963267948966, -1.5707963267948966]
