"""Visual obstacle positioning (paper eqs (1)-(8)): synthetic camera, pipeline, detections.

Importing this package does not import OpenCV: the cv2-using modules (``render``,
``pipeline``, ``templates``) load on first use of their names. Install the ``perception`` extra
(``pip install acodwa_env[perception]``) to use them.

Main entry points: :class:`Perception` (``observe(robot_pose, objects, rng)`` and
``detect(frame, robot_pose)``), :func:`encode_detections` and the config classes.
"""

from __future__ import annotations

import importlib
from typing import Any

from acodwa_env.perception.config import (
    CameraConfig,
    LightingConfig,
    PipelineConfig,
    make_config,
)
from acodwa_env.perception.detection import (
    OBS_COLUMNS,
    Detection,
    Perception,
    encode_detections,
    observation_bounds,
    observe,
)
from acodwa_env.perception.scene import CLASS_SIZES, CLASSES, as_object_array, make_object

_LAZY = {
    "Renderer": "acodwa_env.perception.render",
    "RenderedFrame": "acodwa_env.perception.render",
    "TemplateSet": "acodwa_env.perception.templates",
    "build_templates": "acodwa_env.perception.templates",
    "FrameError": "acodwa_env.perception.pipeline",
    "segment": "acodwa_env.perception.pipeline",
}

__all__ = [
    "CLASSES",
    "CLASS_SIZES",
    "OBS_COLUMNS",
    "CameraConfig",
    "Detection",
    "LightingConfig",
    "Perception",
    "PipelineConfig",
    "as_object_array",
    "encode_detections",
    "make_config",
    "make_object",
    "observation_bounds",
    "observe",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'acodwa_env.perception' has no attribute {name!r}")
