"""The PettingZoo adapter around the simulator, and its single-robot Gymnasium view."""

from acodwa_env.env.single_robot import SingleRobotEnv
from acodwa_env.env.warehouse_env import WarehouseEnv

__all__ = ["SingleRobotEnv", "WarehouseEnv"]
