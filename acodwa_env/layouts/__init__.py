"""Packaged layouts (ASCII maps) and loaders for ASCII, MovingAI and ROS/Nav2 map files."""

from acodwa_env.layouts.loaders import (
    Layout,
    ScenarioTask,
    load_layout,
    load_movingai_scen,
    packaged_file,
    packaged_layouts,
    parse_ascii,
    read_movingai_map,
    read_nav2_map,
)

__all__ = [
    "Layout",
    "ScenarioTask",
    "load_layout",
    "load_movingai_scen",
    "packaged_file",
    "packaged_layouts",
    "parse_ascii",
    "read_movingai_map",
    "read_nav2_map",
]
