"""The PettingZoo adapter around the simulator."""

from acodwa_env.env.warehouse_env import WarehouseEnv

__all__ = ["WarehouseEnv"]
