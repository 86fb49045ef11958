"""Packaged layouts, the seeded layout generator, loaders (ASCII, MovingAI, Nav2) and writers."""

from acodwa_env.layouts.generator import GeneratorParams, generate_layout
from acodwa_env.layouts.layout import Layout
from acodwa_env.layouts.loaders import (
    ScenarioTask,
    load_layout,
    load_movingai_scen,
    packaged_file,
    packaged_layouts,
    parse_ascii,
    read_movingai_map,
    read_nav2_map,
)
from acodwa_env.layouts.writers import save_layout

__all__ = [
    "GeneratorParams",
    "Layout",
    "ScenarioTask",
    "generate_layout",
    "load_layout",
    "load_movingai_scen",
    "packaged_file",
    "packaged_layouts",
    "parse_ascii",
    "read_movingai_map",
    "read_nav2_map",
    "save_layout",
]
