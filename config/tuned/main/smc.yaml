# Controller preset smc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set main, seeds 1-3, commit 6acadb0; best trial 133: 0.2234 mrad).
# tuning: seed=0 trials=200 set=main seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=133 best_mrad=0.2234
# Use: controller_node --ros-args --params-file smc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "smc"
    smc.lambda: [107.3415806697819, 123.19871744398766]
    smc.gamma: [3.5266176276946695, 4.599910550100589]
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
