# Controller preset hnismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set main, seeds 1-3, commit 6acadb0; best trial 173: 0.1904 mrad).
# tuning: seed=0 trials=200 set=main seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=173 best_mrad=0.1904
# Use: controller_node --ros-args --params-file hnismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "hnismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [5476.307645514964, 6161.192182737766]
    nismc.beta: [97.82138738124826, 101.67489804592338]
    nismc.gamma: [2.4851901088520636, 0.8193159772576081]
    hnismc.xi1: [0.007004578874909283, 0.018377136300677895]
    hnismc.xi2: [0.01205169726328329, 0.053752680030673135]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
