# Controller preset nismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set paper, seeds 1-3, commit 6acadb0; best trial 180: 2.41 mrad).
# tuning: seed=0 trials=200 set=paper seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=180 best_mrad=2.41
# Use: controller_node --ros-args --params-file nismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "nismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [285.38552453831915, 43.21020197156852]
    nismc.beta: [11.52745220589326, 16.29230843791086]
    nismc.gamma: [0.7666710043629434, 1.7644474680824844]
    hnismc.xi1: [0.05, 0.05]
    hnismc.xi2: [0.05, 0.05]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
