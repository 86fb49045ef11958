# ACO-DWA with lidar obstacles versus camera obstacles (the paper's eqs 1-8 positioning) on the
# paper's multi-robot handling scenario. Both policies get the same observations (lidar and camera
# detections, the camera at 5 Hz); aco_dwa_camera takes moving obstacles from the camera only,
# static ones from the floor plan (docs/planners_local.md, obstacle_source).
#   python -m baselines.evaluate configs/experiments/camera.yaml
name: camera
scenarios:
  handling4_camera:
    env: configs/env/paper_multi.yaml
    overrides:
      n_robots: 4
      tasks.mode: handling
      obstacles.n_workers: 4
      max_cycles: 300
      perception.enabled: true
      perception.every: 2
policies: [aco_dwa, aco_dwa_camera]
seeds: {count: 10, base: 0}
baseline: aco_dwa
output: results/camera
workers: 2
trajectory_seeds: 1
