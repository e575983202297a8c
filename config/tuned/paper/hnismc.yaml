# Controller preset hnismc, tuned by `arm2dof tune` (seed 0, 200 trials, scenario set paper, seeds 1-3, commit 6acadb0; best trial 180: 1.888 mrad).
# tuning: seed=0 trials=200 set=paper seeds=1,2,3 duration=10 transient=1 commit=6acadb0 best_trial=180 best_mrad=1.888
# Use: controller_node --ros-args --params-file hnismc.yaml
arm2dof_controller:
  ros__parameters:
    controller: "hnismc"
    smc.lambda: [50.0, 50.0]
    smc.gamma: [10.0, 10.0]
    nismc.alpha: [885.3096558138842, 560.0813022753316]
    nismc.beta: [17.32671432928654, 2.743631922702023]
    nismc.gamma: [0.22008207468904067, 0.30753767333609056]
    hnismc.xi1: [0.7104285741200235, 0.003394534929824613]
    hnismc.xi2: [0.02726355292691243, 0.0020161225802191327]
    hnismc.sign: "paper"
    switching.surface: "error"
    switching.function: "sign"
    switching.boundary_layer: [0.0, 0.0]
    switching.derivative_boundary_layer: [0.0, 0.0]
