# A small open scenario for quick learning experiments: 2 robots on a 10 x 10 m floor.
layout: open_10x10
n_robots: 2
max_cycles: 200
tasks:
  min_distance: 3.0
