# Controller preset nismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set main, seeds 1-3, commit 6acadb0; best trial 199: 0.1992 mrad).
# tuning: seed=0 trials=200 set=main seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=199 best_mrad=0.1992
# Use: controller_node --ros-args --params-file nismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "nismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [2226.7441692526936, 6415.499844272959]
    nismc.beta: [103.64580572372309, 85.94354242080006]
    nismc.gamma: [3.2927747455051795, 1.1718698633060824]
    hnismc.xi1: [0.05, 0.05]
    hnismc.xi2: [0.05, 0.05]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
