# Controller preset hnismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set sensors, seeds 1-3, commit 6acadb0; best trial 190: 0.1051 mrad).
# tuning: seed=0 trials=200 set=sensors seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=190 best_mrad=0.1051
# Use: controller_node --ros-args --params-file hnismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "hnismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [1478.365370270648, 6332.919527102948]
    nismc.beta: [140.10167826119704, 81.06064944676895]
    nismc.gamma: [2.506515147637016, 1.5369309613689806]
    hnismc.xi1: [0.013711513184129543, 0.17115036195854713]
    hnismc.xi2: [0.058341542193377116, 0.0022876008061913974]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
