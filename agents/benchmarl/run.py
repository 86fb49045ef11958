"""BenchMARL's Hydra CLI with the warehouse task registered.

``python -m agents.benchmarl.run algorithm=mappo`` (or ``ippo``, ``masac``, ...) trains on
``task=acodwa/warehouse`` with BenchMARL's algorithm, model and experiment configs; every Hydra
override of ``benchmarl/run.py`` works (``experiment.max_n_iters=10``,
``task.n_robots=8``, ``hydra.run.dir=runs/benchmarl/mappo``).
"""

from __future__ import annotations

import hydra
from benchmarl.hydra_config import load_experiment_from_hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from agents.benchmarl.task import register


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    """Runs one BenchMARL experiment from the Hydra config."""
    register()
    task_name = HydraConfig.get().runtime.choices["task"]
    experiment = load_experiment_from_hydra(cfg, task_name=task_name)
    experiment.run()


if __name__ == "__main__":
    main()
