# Controller preset smc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set robustness, seeds 1-3, commit 6acadb0; best trial 21: 18.54 mrad).
# tuning: seed=0 trials=200 set=robustness seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=21 best_mrad=18.54
# Use: controller_node --ros-args --params-file smc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "smc"
    smc.lambda: [142.20310930233387, 137.22844823514495]
    smc.gamma: [10.679748002999693, 11.578331436405158]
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
