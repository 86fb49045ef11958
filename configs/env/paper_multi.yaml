# Multi-robot handling on the paper's site with walking workers (n_robots set per experiment).
layout: paper_30x30
n_robots: 4
max_cycles: 1200
tasks:
  mode: handling
obstacles:
  n_workers: 4
  worker_speed: 0.8
