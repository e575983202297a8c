# Controller preset hnismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set robustness, seeds 1-3, commit 6acadb0; best trial 150: 1.479 mrad).
# tuning: seed=0 trials=200 set=robustness seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=150 best_mrad=1.479
# Use: controller_node --ros-args --params-file hnismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "hnismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [7525.774727273605, 12222.1547969921]
    nismc.beta: [21.008089634968666, 70.23376555871583]
    nismc.gamma: [0.11387425064401337, 1.1728672411193621]
    hnismc.xi1: [0.006189744742276442, 0.19774830107884692]
    hnismc.xi2: [0.003270449126662387, 0.0028825630857677504]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
