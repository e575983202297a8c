# Controller preset nismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set sensors, seeds 1-3, commit 6acadb0; best trial 148: 0.1013 mrad).
# tuning: seed=0 trials=200 set=sensors seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=148 best_mrad=0.1013
# Use: controller_node --ros-args --params-file nismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "nismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [6476.494008718125, 6621.466334491819]
    nismc.beta: [111.32462129516516, 115.40259801116402]
    nismc.gamma: [2.3422211351433444, 1.5845358286558955]
    hnismc.xi1: [0.05, 0.05]
    hnismc.xi2: [0.05, 0.05]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
