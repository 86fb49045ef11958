"""The shipped configurations (env, planners, train, experiments) as package data.

Installed as the package ``acodwa_configs`` (``pyproject.toml`` maps it onto this folder), so a
wheel install finds ``make_policy("aco_dwa")`` and ``parallel_env("paper_single")`` without the
repository; see :func:`acodwa_env.config.shipped_config`.
"""
