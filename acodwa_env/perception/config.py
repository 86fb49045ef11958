"""Validated, frozen configuration of the camera, the scene lighting and the vision pipeline.

Three models, in the style of :mod:`acodwa_env.config` (every field has a unit and a
description, unknown keys are errors):

* :class:`CameraConfig`: the robot's pinhole camera (intrinsics, mount, sensor noise).
* :class:`LightingConfig`: the lighting of one frame (what the simulator varies; the robot does
  not know it).
* :class:`PipelineConfig`: parameters of the stages of eqs (3)-(8).

Use :func:`make_config` to build one from a mapping with errors turned into
:class:`acodwa_env.errors.ConfigError`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, Field, ValidationError, model_validator

from acodwa_env.config import FrozenConfig, format_validation_error
from acodwa_env.errors import ConfigError


class CameraConfig(FrozenConfig):
    """A forward-looking pinhole camera on a robot, tilted down by ``tilt`` (eqs (1)-(2))."""

    width: int = Field(320, ge=64, le=1920, description="image width, pixels")
    height: int = Field(240, ge=48, le=1440, description="image height, pixels")
    hfov: float = Field(
        math.radians(60.0), gt=0.2, lt=2.6, description="horizontal field of view, rad"
    )
    focal_px: float | None = Field(
        None,
        gt=10,
        le=10_000,
        description="focal length k1*f, pixels; None derives it from hfov (giving both is an "
        "error unless they agree)",
    )
    mount_height: float = Field(
        0.8, gt=0.05, le=5.0, description="camera height H above the floor, m"
    )
    mount_forward: float = Field(
        0.3, ge=-2.0, le=2.0, description="camera position ahead of the robot centre, m"
    )
    tilt: float = Field(
        0.2, ge=0.0, le=1.2, description="downward pitch alpha of the optical axis, rad"
    )
    max_range: float = Field(8.0, gt=0.5, le=50.0, description="detections farther are dropped, m")
    noise_std: float = Field(
        2.0, ge=0.0, le=60.0, description="Gaussian sensor noise, grey levels (0-255)"
    )
    blur_sigma: float = Field(0.6, ge=0.0, le=5.0, description="optical Gaussian blur, pixels")

    @model_validator(mode="after")
    def _check_focal(self) -> CameraConfig:
        if self.focal_px is not None and "hfov" in self.model_fields_set:
            implied = 2.0 * math.atan(0.5 * self.width / self.focal_px)
            if abs(implied - self.hfov) > 1e-3:
                raise ValueError(
                    f"focal_px={self.focal_px} implies hfov={implied:.4f} rad but hfov="
                    f"{self.hfov:.4f} was given; give only one of them"
                )
        v_half = math.atan(0.5 * self.height / self.focal)
        if self.tilt + v_half >= math.pi / 2 - 0.05:
            raise ValueError(
                f"tilt={self.tilt:.3f} rad plus the vertical half-FOV {v_half:.3f} rad looks "
                "straight down; lower the tilt or the field of view"
            )
        return self

    @property
    def focal(self) -> float:
        """Focal length in pixels (``k1 f`` of eq (2))."""
        if self.focal_px is not None:
            return float(self.focal_px)
        return 0.5 * self.width / math.tan(0.5 * self.hfov)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (rows, columns)."""
        return self.height, self.width


class LightingConfig(FrozenConfig):
    """Lighting of one frame: exposure, response curve, light gradient and cast shadows.

    Diffuse shading of faces uses the warehouse's fixed ceiling light (known to the robot's
    expected view); this config holds what changes from frame to frame and the robot does not
    know.

    The camera records ``I = 255 * clip(gain * s(u, v) * L) ** response_gamma`` with ``L`` the
    linear radiance in [0, 1] and ``s`` a linear gradient across the image.
    """

    gain: float = Field(1.0, gt=0.05, le=5.0, description="global exposure/lighting gain")
    response_gamma: float = Field(
        1.0, gt=0.2, le=5.0, description="exponent of the camera response curve"
    )
    gradient: float = Field(
        0.0, ge=0.0, le=0.9, description="relative gain change from image centre to edge"
    )
    gradient_angle: float = Field(0.0, description="direction of the gain gradient, rad")
    shadows: bool = Field(True, description="dynamic objects cast shadows on the floor")
    shadow_strength: float = Field(
        0.5, ge=0.0, le=0.95, description="fraction of light removed inside a shadow"
    )
    light_elevation: float = Field(
        1.0, gt=0.1, le=math.pi / 2, description="elevation of the shadow-casting light, rad"
    )
    light_azimuth: float = Field(0.7, description="world azimuth of the shadow-casting light, rad")


class PipelineConfig(FrozenConfig):
    """Parameters of the obstacle-positioning pipeline (eqs (3)-(8))."""

    median_ksize: int = Field(3, ge=1, le=9, description="median filter aperture, px (eq 3)")
    mean_ksize: int = Field(3, ge=1, le=9, description="mean filter aperture, px (eq 3)")
    fit_stride: int = Field(3, ge=1, le=16, description="pixel stride of the eq-6 gamma fit")
    clahe_clip: float = Field(2.0, gt=0, le=40, description="CLAHE clip limit (eqs 4-5)")
    delta: float = Field(
        22.0, gt=0, le=255, description="background difference threshold delta, grey levels (eq 7)"
    )
    delta_sigmas: float = Field(
        4.0, ge=0, le=20, description="delta is at least this many residual noise sigmas"
    )
    shadow_ratio_min: float = Field(
        0.35, ge=0, le=1, description="lowest frame/background ratio still taken as shade"
    )
    shadow_ratio_max: float = Field(
        0.92, ge=0, le=1.5, description="highest frame/background ratio taken as shade"
    )
    shadow_ncc: float = Field(
        0.4, ge=-1, le=1, description="texture correlation above which a dark pixel is shade"
    )
    shadow_ratio_cv: float = Field(
        0.06, ge=0, le=1, description="local ratio variation below which a dark pixel is shade"
    )
    shadow_grow: int = Field(
        3, ge=0, le=50, description="dilation steps growing shade into darker floor, px"
    )
    open_ksize: int = Field(3, ge=1, le=15, description="morphological opening kernel, px")
    close_ksize: int = Field(5, ge=1, le=25, description="morphological closing kernel, px")
    vclose_ksize: int = Field(
        11, ge=1, le=101, description="vertical closing kernel joining stacked parts, px"
    )
    min_area: int = Field(40, ge=1, le=100_000, description="smallest blob kept, px")
    zeta0: float = Field(0.55, ge=-1, le=1, description="cosine-similarity threshold zeta_0 (eq 8)")
    split_depth: int = Field(
        2, ge=0, le=4, description="levels of recursive splitting of merged blobs (0: off)"
    )
    split_penalty: float = Field(
        0.08, ge=0, le=1, description="score cost of each extra part when splitting a blob"
    )
    split_above: float = Field(
        0.8, ge=-1, le=1, description="blobs matching a template this well are not split"
    )
    nms_radius: float = Field(
        0.45, ge=0, le=5, description="of detections closer than this, the best zeta stays, m"
    )
    split_max_cuts: int = Field(
        3, ge=1, le=16, description="cut candidates tried per direction and blob"
    )
    keep_unmatched: bool = Field(
        False, description="report blobs below zeta_0 as class 'unknown' instead of dropping"
    )

    @model_validator(mode="after")
    def _check(self) -> PipelineConfig:
        for key in ("median_ksize", "mean_ksize"):
            if getattr(self, key) % 2 == 0:
                raise ValueError(f"{key}={getattr(self, key)} must be odd (3, 5, ...)")
        if self.shadow_ratio_min >= self.shadow_ratio_max:
            raise ValueError(
                f"shadow_ratio_min={self.shadow_ratio_min} must be below "
                f"shadow_ratio_max={self.shadow_ratio_max}"
            )
        return self


_M = TypeVar("_M", bound=BaseModel)


def make_config(cls: type[_M], data: Mapping[str, Any] | _M | None = None) -> _M:
    """Validates ``data`` as ``cls``, raising :class:`ConfigError` that names each bad key.

    Args:
        cls: one of the config classes of this module.
        data: a mapping, an instance (returned as is) or None for the defaults.

    Returns:
        The frozen config.

    Raises:
        ConfigError: on an unknown key or a value out of range.
    """
    if isinstance(data, cls):
        return data
    try:
        return cls.model_validate(dict(data or {}))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, "", cls.__name__)) from None
