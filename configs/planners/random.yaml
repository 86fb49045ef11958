# Uniform random actions: the floor of every comparison.
policy: random
description: uniform random actions (acodwa_env.policy.RandomPolicy)
