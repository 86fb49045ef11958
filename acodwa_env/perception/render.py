"""Synthetic camera: vectorised column ray casting of the warehouse from a robot pose.

Algorithm (fast and exact for vertical prisms):

1. Render a *level* virtual view (optical axis parallel to the floor). There every image
   column is one vertical plane, so a prism hit in a column covers one contiguous run of rows:
   2-D ray casting per column (``n_prisms x n_columns`` slab / circle tests) gives the entry
   and exit distances, and each prism paints its row runs into a z-buffer keyed by the entry
   distance (exact for disjoint convex footprints; the top face is the run between the exit and
   entry rows when the camera is higher than the prism).
2. Shade: floor texture at the floor point of each pixel (precomputed per pixel in the robot
   frame), material textures as functions of (face coordinate, height), Lambert shading under
   the fixed ceiling light, cast shadows of dynamic objects (floor points inside the swept
   footprint polygon).
3. Warp the linear-radiance view into the tilted camera with the rotation homography
   ``K R K_v^-1`` (one ``cv2.remap``), apply lighting gain, gradient and response curve, blur
   and Gaussian noise.

The static part (shelves, walls) is cast once per pose and shared by the frame and the
*expected view* (eq 7's background B), which is rendered under nominal lighting. For the static
boxes, steps 1-2 run as one compiled pass per column
(:func:`acodwa_env.perception.kernels.static_level_view`, the default ``method="kernel"``); the
numpy version (``method="reference"``) stays callable and gives the same level image (the tests
compare them bit for bit).
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.layouts.layout import Layout
from acodwa_env.perception import kernels as kn
from acodwa_env.perception import scene as sc
from acodwa_env.perception.camera import PinholeCamera
from acodwa_env.perception.config import CameraConfig, LightingConfig
from acodwa_env.perception.shading import albedo, in_shadows

_FAR = 200.0
_NOMINAL = LightingConfig(gradient=0.0, shadows=False)


@dataclass(frozen=True)
class RenderedFrame:
    """One camera frame and its ground truth.

    Attributes:
        image: (H, W) uint8 grey frame as the camera records it.
        expected: (H, W) uint8 expected view of the static map from the same pose (eq 7's B).
        object_mask: (H, W) int16, index of the dynamic object seen at each pixel, else -1.
        objects: the (n, 7) object rows that were rendered.
    """

    image: NDArray[np.uint8]
    expected: NDArray[np.uint8]
    object_mask: NDArray[np.int16]
    objects: NDArray[np.float64]


@dataclass
class _Cast:
    depth: NDArray[np.float64]
    label: NDArray[np.int64]
    top: NDArray[np.bool_]
    t_in: NDArray[np.float64]
    nx: NDArray[np.float64]
    ny: NDArray[np.float64]
    fu: NDArray[np.float64]
    prims: sc.Primitives


@dataclass
class _Static:
    """The static map cast from one pose: level-view image, floor pixels and their points."""

    cast: _Cast | None  # None: the z-buffer was not kept (expected view only)
    image: NDArray[np.float32]
    floor: NDArray[np.uint8]
    origin: tuple[float, float, float, float]  # camera x, y, cos and sin of the heading
    renderer: Renderer
    _pts: tuple[NDArray[np.intp], ...] | None = None

    def floor_points(self) -> tuple[NDArray, ...]:
        """Rows, columns and world (x, y) of the floor pixels (computed on first use)."""
        if self._pts is None:
            r = self.renderer
            ox, oy, c, s = self.origin
            rows, cols = np.nonzero(self.floor)
            fwd = r.floor_fwd_of_row[rows]
            fx = ox + fwd * (c + r.col_a[cols] * s)
            fy = oy + fwd * (s - r.col_a[cols] * c)
            self._pts = (rows, cols, fx, fy)
        return self._pts


class Renderer:
    """Renders a layout from robot poses with a :class:`CameraConfig`.

    Args:
        layout: the floor plan (shelves are its occupied cells).
        camera: the camera configuration.
        shelf_height: shelf height, m.
        walls: close the room with perimeter walls.
        texture_seed: seed of the fixed floor texture (not a source of per-frame randomness).
    """

    def __init__(
        self,
        layout: Layout,
        camera: CameraConfig,
        *,
        shelf_height: float = 2.0,
        walls: bool = True,
        texture_seed: int = 7,
    ) -> None:
        import cv2

        self.layout = layout
        self.camera = PinholeCamera(camera)
        self.config = camera
        self.static = sc.static_primitives(layout, shelf_height=shelf_height, walls=walls)
        self.ceiling_light = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])
        self._setup_virtual()
        tex_rng = np.random.default_rng(texture_seed)
        tex = tex_rng.normal(0.0, 1.0, (64, 64)).astype(np.float32)
        tex = np.asarray(cv2.resize(tex, (256, 256), interpolation=cv2.INTER_CUBIC), np.float32)
        self._floor_tex = (0.09 * tex / tex.std()).astype(np.float32)
        self._cache_key: tuple[tuple[float, float, float], str] | None = None
        self._cache: _Static | None = None
        self._kernel_ok = bool(
            (self.static.kind == sc.BOX).all()
            and np.isin(self.static.material, (sc.SHELF, sc.WALL)).all()
        )

    # ------------------------------------------------------------------ setup
    def _setup_virtual(self) -> None:
        import cv2

        cam, cfg = self.camera, self.config
        w, h = cfg.width, cfg.height
        u = np.concatenate([np.arange(w), np.arange(w), np.zeros(h), np.full(h, w - 1.0)])
        v = np.concatenate([np.zeros(w), np.full(w, h - 1.0), np.arange(h), np.arange(h)])
        ca, sa = math.cos(cam.alpha), math.sin(cam.alpha)
        m = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])  # level -> tilted
        rays = np.stack([(u - cam.cx) / cam.f, (v - cam.cy) / cam.f, np.ones_like(u)], 1) @ m
        ul, vl = cam.f * rays[:, 0] / rays[:, 2], cam.f * rays[:, 1] / rays[:, 2]
        self.fv = cam.f
        self.cxv = -math.floor(ul.min()) + 2.0
        self.cyv = -math.floor(vl.min()) + 2.0
        self.wv = math.ceil(ul.max() + self.cxv) + 3
        self.hv = math.ceil(vl.max() + self.cyv) + 3
        hom = cam.level_homography(self.fv, self.cxv, self.cyv)
        gu, gv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        src = np.stack([gu, gv, np.ones_like(gu)], -1) @ np.linalg.inv(hom).T
        mx = (src[..., 0] / src[..., 2]).astype(np.float32)
        my = (src[..., 1] / src[..., 2]).astype(np.float32)
        self._map1, self._map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        self._nmx, self._nmy = np.rint(mx).astype(np.intp), np.rint(my).astype(np.intp)
        self.col_a = (np.arange(self.wv) - self.cxv) / self.fv  # lateral slope of each column
        self.row_s = (self.cyv - np.arange(self.hv)) / self.fv  # elevation slope of each row
        below = self.row_s < -1e-6
        self._floor_rows = np.flatnonzero(below)
        fwd = np.where(below, cam.H / np.maximum(-self.row_s, 1e-9), np.inf)
        self.floor_fwd_of_row = fwd  # forward distance of the floor seen by each level row
        self._floor_fwd = fwd[self._floor_rows]  # forward distance of each floor row
        # flat level-view index of the nearest level pixel of every camera pixel
        self._near = (
            np.clip(self._nmy, 0, self.hv - 1) * self.wv + np.clip(self._nmx, 0, self.wv - 1)
        ).astype(np.int32)
        self._wtab = kn.bilinear_table()
        gx, gy = np.meshgrid(np.arange(w) - 0.5 * (w - 1), np.arange(h) - 0.5 * (h - 1))
        self._grad_x, self._grad_y = (
            (gx / (0.5 * w)).astype(np.float32),
            (gy / (0.5 * w)).astype(np.float32),
        )

    # ------------------------------------------------------------------ ray casting
    def _cast(self, pose: tuple[float, float, float], prims: sc.Primitives) -> _Cast:
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        ox = x + c * self.config.mount_forward
        oy = y + s * self.config.mount_forward
        dx = (c + self.col_a * s)[None, :]  # per unit forward distance
        dy = (s - self.col_a * c)[None, :]
        n, w = prims.n, self.wv
        t_in = np.full((n, w), np.inf)
        t_out = np.full((n, w), np.inf)
        nx, ny, fu = np.zeros((n, w)), np.zeros((n, w)), np.zeros((n, w))
        box = prims.kind == sc.BOX
        if box.any():
            b = np.flatnonzero(box)
            cb, sb = prims.cos[b][:, None], prims.sin[b][:, None]
            rx, ry = ox - prims.cx[b][:, None], oy - prims.cy[b][:, None]
            lx, ly = cb * rx + sb * ry, -sb * rx + cb * ry
            ldx, ldy = cb * dx + sb * dy, -sb * dx + cb * dy
            hx, hy = prims.hx[b][:, None], prims.hy[b][:, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                ix, iy = (
                    1.0 / np.where(np.abs(ldx) < 1e-12, 1e-12, ldx),
                    1.0 / np.where(np.abs(ldy) < 1e-12, 1e-12, ldy),
                )
            tx1, tx2 = (-hx - lx) * ix, (hx - lx) * ix
            ty1, ty2 = (-hy - ly) * iy, (hy - ly) * iy
            txn, tyn = np.minimum(tx1, tx2), np.minimum(ty1, ty2)
            tin = np.maximum(txn, tyn)
            tout = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
            ok = (tout > tin) & (tin > 1e-3)
            xface = txn >= tyn
            lnx = np.where(xface, -np.sign(ldx), 0.0)
            lny = np.where(xface, 0.0, -np.sign(ldy))
            t_in[b] = np.where(ok, tin, np.inf)
            t_out[b] = np.where(ok, tout, np.inf)
            nx[b], ny[b] = cb * lnx - sb * lny, sb * lnx + cb * lny
            fu[b] = np.where(xface, ly + tin * ldy + hy, lx + tin * ldx + hx)
        cyl = ~box
        if cyl.any():
            k = np.flatnonzero(cyl)
            rx, ry = ox - prims.cx[k][:, None], oy - prims.cy[k][:, None]
            r = prims.hx[k][:, None]
            qa = dx * dx + dy * dy
            qb = 2.0 * (dx * rx + dy * ry)
            qc = rx * rx + ry * ry - r * r
            disc = qb * qb - 4.0 * qa * qc
            sq = np.sqrt(np.maximum(disc, 0.0))
            tin = (-qb - sq) / (2.0 * qa)
            ok = (disc > 0) & (tin > 1e-3)
            t_in[k] = np.where(ok, tin, np.inf)
            t_out[k] = np.where(ok, (-qb + sq) / (2.0 * qa), np.inf)
            px, py = rx + tin * dx, ry + tin * dy
            nx[k], ny[k] = px / r, py / r
            fu[k] = np.arctan2(py, px) * r
        depth = np.full((self.hv, w), np.inf)
        label = np.full((self.hv, w), -1, dtype=np.int64)
        top = np.zeros((self.hv, w), dtype=bool)
        rows = np.arange(self.hv, dtype=np.float64)[:, None]
        H, f, cyv = self.camera.H, self.fv, self.cyv
        for p in np.flatnonzero(np.isfinite(t_in).any(axis=1) & (t_in.min(axis=1) < _FAR)):
            cols = np.flatnonzero(np.isfinite(t_in[p]))
            c0, c1 = int(cols[0]), int(cols[-1]) + 1
            ti, to = t_in[p, c0:c1], t_out[p, c0:c1]
            side_top = cyv - f * (prims.z1[p] - H) / ti
            lo = cyv - f * (prims.z1[p] - H) / to if prims.z1[p] < H else side_top
            hi = cyv - f * (prims.z0[p] - H) / ti
            if prims.z0[p] > H:
                hi = cyv - f * (prims.z0[p] - H) / to
            r0 = max(math.floor(np.nanmin(lo)), 0)
            r1 = min(math.ceil(np.nanmax(hi)) + 1, self.hv)
            if r1 <= r0:
                continue
            rr = rows[r0:r1]
            cover = (rr >= lo[None]) & (rr <= hi[None]) & np.isfinite(ti)[None]
            dz = depth[r0:r1, c0:c1]
            closer = cover & (ti[None] < dz)
            dz[closer] = np.broadcast_to(ti[None], closer.shape)[closer]
            label[r0:r1, c0:c1][closer] = p
            top[r0:r1, c0:c1][closer] = np.broadcast_to(rr < side_top[None], closer.shape)[closer]
        return _Cast(depth, label, top, t_in, nx, ny, fu, prims)

    # ------------------------------------------------------------------ shading
    def _static_view(
        self, pose: tuple[float, float, float], method: str = "kernel", full: bool = True
    ) -> _Static:
        """Static cast and its shaded linear image for ``pose`` (cached for the last pose).

        Args:
            pose: robot pose (x, y, theta).
            method: ``"kernel"`` (compiled, the default) or ``"reference"`` (numpy: the
                general ``_cast`` and per-pixel shading); both give the same level image.
            full: also keep the per-pixel z-buffer (``cast``), which a frame with dynamic
                objects needs; the expected view does not.
        """
        if method not in ("kernel", "reference"):
            raise ValueError(f"method must be 'kernel' or 'reference', got {method!r}")
        key = (pose, method)
        st = self._cache
        if self._cache_key == key and st is not None and (st.cast is not None or not full):
            return st
        if method == "kernel" and self._kernel_ok:
            st = self._static_view_kernel(pose, full)
        else:
            st = self._static_view_reference(pose)
        self._cache = st
        self._cache_key = key
        return st

    def _origin(self, pose: tuple[float, float, float]) -> tuple[float, float, float, float]:
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        return x + c * self.config.mount_forward, y + s * self.config.mount_forward, c, s

    def _static_view_kernel(self, pose: tuple[float, float, float], full: bool) -> _Static:
        """The static view from the compiled column pass (:func:`kernels.static_level_view`)."""
        import cv2

        ox, oy, c, s = self._origin(pose)
        p = self.static
        lx, ly, lz = (float(v) for v in self.ceiling_light)
        img, floor, depth, label, top, t_in, nx, ny, fu = kn.static_level_view(
            ox, oy, c, s, self.col_a, self.row_s, self.camera.H, self.fv, self.cyv, _FAR,
            p.cx, p.cy, p.cos, p.sin, p.hx, p.hy, p.z0, p.z1, p.material,
            self._floor_tex, lx, ly, lz, full,
        )  # fmt: skip
        # the kernel writes (column, row) arrays: the views below are their transposes, the
        # image is transposed row-major for the warp
        cast = _Cast(depth.T, label.T, top.T, t_in, nx, ny, fu, p) if full else None
        return _Static(cast, cv2.transpose(img), floor.T, (ox, oy, c, s), self)

    def _static_view_reference(self, pose: tuple[float, float, float]) -> _Static:
        """The static view with numpy: :meth:`_cast`, then floor texture and hit shading."""
        cast = self._cast(pose, self.static)
        img = np.full((self.hv, self.wv), 0.28, dtype=np.float32)  # ceiling
        ox, oy, c, s = self._origin(pose)
        r_idx, c_idx = np.nonzero(cast.label[self._floor_rows] < 0)
        fwd = self._floor_fwd[r_idx]
        fx = ox + fwd * (c + self.col_a[c_idx] * s)
        fy = oy + fwd * (s - self.col_a[c_idx] * c)
        tx = np.floor(fx / 0.04).astype(np.int64) & 255
        ty = np.floor(fy / 0.04).astype(np.int64) & 255
        val = 0.5 + self._floor_tex[ty, tx]
        seam = (np.mod(fx, 1.0) < 0.03) | (np.mod(fy, 1.0) < 0.03)
        rows = self._floor_rows[r_idx]
        img[rows, c_idx] = np.where(seam, val - 0.17, val)
        hit = cast.label >= 0
        img[hit] = self._shade_hits(cast, hit)
        floor = np.zeros((self.hv, self.wv), dtype=np.uint8)
        floor[rows, c_idx] = 1
        return _Static(cast, img, floor, (ox, oy, c, s), self, (rows, c_idx, fx, fy))

    def _shade_hits(self, cast: _Cast, hit: NDArray[np.bool_]) -> NDArray[np.float32]:
        """Lambert-shaded albedo of the prism pixels selected by ``hit``."""
        rows, cols = np.nonzero(hit)
        p = cast.label[rows, cols]
        z = self.camera.H + cast.t_in[p, cols] * self.row_s[rows]
        fu = cast.fu[p, cols]
        top = cast.top[rows, cols]
        lx, ly, lz = self.ceiling_light
        lam = np.where(top, lz, np.maximum(cast.nx[p, cols] * lx + cast.ny[p, cols] * ly, 0.0))
        mat = cast.prims.material[p]
        alb = np.empty(p.shape)
        for m in np.unique(mat):
            sel = mat == m
            alb[sel] = albedo(int(m), fu[sel], z[sel], top[sel], cast.prims.z1[p[sel]])
        return (alb * (0.6 + 0.4 * lam)).astype(np.float32)

    # ------------------------------------------------------------------ public API
    def _finish(self, lin: NDArray[np.float32], lighting: LightingConfig) -> NDArray[np.float32]:
        import cv2

        out = cv2.remap(lin, self._map1, self._map2, cv2.INTER_LINEAR)
        g = lighting.gain
        if lighting.gradient > 0:
            ca, sa = math.cos(lighting.gradient_angle), math.sin(lighting.gradient_angle)
            g = g * (1.0 + lighting.gradient * (ca * self._grad_x + sa * self._grad_y))
        out = 255.0 * np.clip(out * g, 0.0, 1.0) ** lighting.response_gamma
        if self.config.blur_sigma > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.config.blur_sigma)
        return out.astype(np.float32)

    def expected(
        self, pose: ArrayLike, method: str = "kernel"
    ) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
        """The expected view from ``pose`` (eq 7's B) and where it shows the floor.

        The static map under nominal lighting, noise free: the robot knows the floor plan and
        its pose. With ``method="kernel"`` the level view is cast and shaded by
        :func:`kernels.static_level_view` and warped into the camera by
        :func:`kernels.warp_expected` (bit-exact with ``cv2.remap``), then blurred like a
        frame; ``"reference"`` is the numpy cast and shading with ``cv2.remap``. Both give
        the same images.

        Args:
            pose: robot pose (x, y, theta).
            method: ``"kernel"`` or ``"reference"``.

        Returns:
            ``(view, floor)``: (h, w) uint8 and (h, w) bool.
        """
        import cv2

        st = self._static_view(_pose_key(pose), method, full=False)
        # the numpy path: the reference, or a static scene the kernel does not draw
        if method == "reference" or not st.floor.flags.f_contiguous:
            view = np.clip(np.rint(self._finish(st.image, _NOMINAL)), 0, 255).astype(np.uint8)
            rows, cols, _, _ = st.floor_points()
            level = np.zeros((self.hv, self.wv), dtype=bool)
            level[rows, cols] = True
            iy, ix = np.clip(self._nmy, 0, self.hv - 1), np.clip(self._nmx, 0, self.wv - 1)
            return view, level[iy, ix]
        lin, floor = kn.warp_expected(
            st.image, cv2.transpose(st.floor.T), self._map1, self._map2, self._wtab, self._near
        )
        if self.config.blur_sigma > 0:
            lin = cv2.GaussianBlur(lin, (0, 0), self.config.blur_sigma)
        return cv2.convertScaleAbs(lin), floor  # rounds half to even, saturates: np.rint + clip

    def expected_floor(self, pose: ArrayLike, method: str = "kernel") -> NDArray[np.bool_]:
        """Where the expected view from ``pose`` shows the floor (the map is known)."""
        return self.expected(pose, method)[1]

    def expected_view(self, pose: ArrayLike, method: str = "kernel") -> NDArray[np.uint8]:
        """The static map seen from ``pose`` under nominal lighting, noise free (eq 7's B).

        See :meth:`expected` (which also returns the floor mask).
        """
        return self.expected(pose, method)[0]

    def render(
        self,
        pose: ArrayLike,
        objects: ArrayLike | None = None,
        *,
        lighting: LightingConfig | None = None,
        rng: np.random.Generator | None = None,
        with_expected: bool = True,
        method: str = "kernel",
    ) -> RenderedFrame:
        """Renders the camera frame of a robot at ``pose`` with dynamic ``objects``.

        Args:
            pose: robot pose (x, y, theta) in the world frame.
            objects: rows (x, y, theta, length, width, height, class); see
                :func:`acodwa_env.perception.scene.as_object_array`.
            lighting: lighting of this frame (default: nominal with shadows).
            rng: generator for the sensor noise (None: no noise).
            with_expected: also render the expected view (else it is an empty array).
            method: how the static map is cast and shaded, ``"kernel"`` or ``"reference"``
                (see :meth:`_static_view`; the same image).

        Returns:
            The frame, the expected view and the per-pixel object ground truth.
        """
        key = _pose_key(pose)
        light = lighting or LightingConfig()
        objs = sc.as_object_array(objects)
        st = self._static_view(key, method, full=True)
        cast = typing.cast(_Cast, st.cast)  # full=True keeps the z-buffer
        expected = self.expected_view(key, method) if with_expected else np.zeros((0, 0), np.uint8)
        lin, label, obj_of = st.image, cast.label, cast.prims.obj
        if objs.shape[0]:
            dyn = self._cast(key, sc.object_primitives(objs))
            closer = dyn.depth < cast.depth
            lin = lin.copy()
            if light.shadows and light.shadow_strength > 0:
                rows, cols, fx, fy = st.floor_points()
                shadow = in_shadows(fx, fy, objs, light)
                lin[rows, cols] *= 1.0 - light.shadow_strength * shadow
            lin[closer] = self._shade_hits(dyn, closer)
            label = np.where(closer, dyn.label + cast.prims.n, label)
            obj_of = np.concatenate([obj_of, dyn.prims.obj])
        img = self._finish(lin, light)
        if rng is not None and self.config.noise_std > 0:
            img = img + rng.normal(0.0, self.config.noise_std, img.shape).astype(np.float32)
        obj_of = np.concatenate([obj_of, [-1]])
        lab = obj_of[label].astype(np.int16)  # label -1 indexes the appended -1
        lab = lab[np.clip(self._nmy, 0, self.hv - 1), np.clip(self._nmx, 0, self.wv - 1)]
        image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return RenderedFrame(image, expected, lab, objs)


def _pose_key(pose: ArrayLike) -> tuple[float, float, float]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.size != 3 or not np.isfinite(p).all():
        from acodwa_env.errors import ConfigError

        raise ConfigError(f"robot pose must be 3 finite numbers (x, y, theta), got {pose!r}")
    return float(p[0]), float(p[1]), float(p[2])
