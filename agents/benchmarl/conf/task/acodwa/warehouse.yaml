# The warehouse task: acodwa_env.config.EnvConfig fields (docs/environment.md). Observations are
# always flat; unknown keys and invalid values are ConfigErrors naming the key.
layout: small_warehouse_12x12
n_robots: 4
max_cycles: 200
observation: flat
