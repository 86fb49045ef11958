"""The pymunk simulator: shelves, differential-drive robots, moving obstacles, lidar, contacts.

Nothing here knows about reinforcement learning; :mod:`acodwa_env.env` adapts it to PettingZoo.
"""

from acodwa_env.sim.world import World

__all__ = ["World"]
