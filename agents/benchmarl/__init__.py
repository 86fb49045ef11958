"""BenchMARL on the warehouse: a task (:mod:`agents.benchmarl.task`) and a Hydra CLI.

Optional extra ``benchmarl``. ``python -m agents.benchmarl.run algorithm=mappo`` runs any of
BenchMARL's algorithms (mappo, ippo, masac, maddpg, ...) on the ``acodwa/warehouse`` task with
BenchMARL's own Hydra configs (``docs/rl.md``).
"""
