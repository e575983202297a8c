# Controller preset smc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set sensors, seeds 1-3, commit 6acadb0; best trial 155: 0.1126 mrad).
# tuning: seed=0 trials=200 set=sensors seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=155 best_mrad=0.1126
# Use: controller_node --ros-args --params-file smc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "smc"
    smc.lambda: [160.0390180963162, 159.31162089066362]
    smc.gamma: [3.234933304455458, 3.9030411592103853]
    nismc.alpha: [50.0, 50.0]
    nismc.beta: [800.0, 800.0]
    nismc.gamma: [10.0, 10.0]
    hnismc.xi1: [0.05, 0.05]
    hnismc.xi2: [0.05, 0.05]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
