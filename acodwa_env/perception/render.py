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
*expected view* (eq 7's background B), which is rendered under nominal lighting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.layouts.loaders import Layout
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
    cast: _Cast
    image: NDArray[np.float32]
    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    fx: NDArray[np.float64]
    fy: NDArray[np.float64]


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
        tex = cv2.resize(tex, (256, 256), interpolation=cv2.INTER_CUBIC)
        self._floor_tex = (0.09 * tex / tex.std()).astype(np.float32)
        self._cache_key: tuple[float, float, float] | None = None
        self._cache: _Static | None = None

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
        self._floor_fwd = fwd[self._floor_rows]  # forward distance of each floor row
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
    def _static_view(self, pose: tuple[float, float, float]) -> _Static:
        """Static cast and its shaded linear image for ``pose`` (cached for the last pose)."""
        if self._cache_key == pose and self._cache is not None:
            return self._cache
        cast = self._cast(pose, self.static)
        img = np.full((self.hv, self.wv), 0.28, dtype=np.float32)  # ceiling
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        ox, oy = x + c * self.config.mount_forward, y + s * self.config.mount_forward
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
        self._cache = _Static(cast, img, rows, c_idx, fx, fy)
        self._cache_key = pose
        return self._cache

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

    def expected_floor(self, pose: ArrayLike) -> NDArray[np.bool_]:
        """Where the expected view from ``pose`` shows the floor (the map is known)."""
        st = self._static_view(_pose_key(pose))
        floor = np.zeros((self.hv, self.wv), dtype=bool)
        floor[st.rows, st.cols] = True
        return floor[np.clip(self._nmy, 0, self.hv - 1), np.clip(self._nmx, 0, self.wv - 1)]

    def expected_view(self, pose: ArrayLike) -> NDArray[np.uint8]:
        """The static map seen from ``pose`` under nominal lighting, noise free (eq 7's B)."""
        st = self._static_view(_pose_key(pose))
        return np.clip(np.rint(self._finish(st.image, _NOMINAL)), 0, 255).astype(np.uint8)

    def render(
        self,
        pose: ArrayLike,
        objects: ArrayLike | None = None,
        *,
        lighting: LightingConfig | None = None,
        rng: np.random.Generator | None = None,
        with_expected: bool = True,
    ) -> RenderedFrame:
        """Renders the camera frame of a robot at ``pose`` with dynamic ``objects``.

        Args:
            pose: robot pose (x, y, theta) in the world frame.
            objects: rows (x, y, theta, length, width, height, class); see
                :func:`acodwa_env.perception.scene.as_object_array`.
            lighting: lighting of this frame (default: nominal with shadows).
            rng: generator for the sensor noise (None: no noise).
            with_expected: also render the expected view (else it is an empty array).

        Returns:
            The frame, the expected view and the per-pixel object ground truth.
        """
        key = _pose_key(pose)
        light = lighting or LightingConfig()
        objs = sc.as_object_array(objects)
        st = self._static_view(key)
        expected = self.expected_view(key) if with_expected else np.zeros((0, 0), np.uint8)
        lin, label, obj_of = st.image, st.cast.label, st.cast.prims.obj
        if objs.shape[0]:
            dyn = self._cast(key, sc.object_primitives(objs))
            closer = dyn.depth < st.cast.depth
            lin = lin.copy()
            if light.shadows and light.shadow_strength > 0:
                shadow = in_shadows(st.fx, st.fy, objs, light)
                lin[st.rows, st.cols] *= 1.0 - light.shadow_strength * shadow
            lin[closer] = self._shade_hits(dyn, closer)
            label = np.where(closer, dyn.label + st.cast.prims.n, label)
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
