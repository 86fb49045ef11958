# The packaged default scenario: the paper's 30 x 30 m site, 4 robots, random tasks.
layout: paper_30x30
n_robots: 4
max_cycles: 600
