# Controller preset nismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set robustness, seeds 1-3, commit 6acadb0; best trial 184: 10.76 mrad).
# tuning: seed=0 trials=200 set=robustness seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=184 best_mrad=10.76
# Use: controller_node --ros-args --params-file nismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "nismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [1.5356053077155845, 1610.2744801054384]
    nismc.beta: [190.091968378861, 181.80914616607745]
    nismc.gamma: [7.663147294944241, 0.29751422982776954]
    hnismc.xi1: [0.05, 0.05]
    hnismc.xi2: [0.05, 0.05]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
