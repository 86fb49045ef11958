"""The PettingZoo adapter around the simulator, its single-robot view and its vector env."""

from acodwa_env.env.single_robot import SingleRobotEnv
from acodwa_env.env.vector import VectorWarehouse
from acodwa_env.env.warehouse_env import WarehouseEnv

__all__ = ["SingleRobotEnv", "VectorWarehouse", "WarehouseEnv"]
