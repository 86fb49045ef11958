# The paper's single-robot task: one robot corner to corner across the 30 x 30 m site
# (docs/algorithms.md §0: the 42 m figure is about the site diagonal).
layout: paper_30x30
n_robots: 1
max_cycles: 1100  # T_max = 3 L*/u_max + 30 s (docs/algorithms.md §4.4)
tasks:
  starts: [[0.5, 0.5, 0.0]]
  goals: [[29.5, 29.5]]
