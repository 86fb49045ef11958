from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("cv2")

from acodwa_env.errors import ConfigError
from acodwa_env.layouts import load_layout, parse_ascii
from acodwa_env.perception import (
    OBS_COLUMNS,
    CameraConfig,
    Detection,
    LightingConfig,
    Perception,
    PipelineConfig,
    encode_detections,
    make_config,
    make_object,
    observation_bounds,
)
from acodwa_env.perception.camera import PinholeCamera
from acodwa_env.perception.pipeline import (
    FrameError,
    check_frame,
    denoise,
    equalize,
    fit_photometric,
    gamma_correct,
    segment,
    subtract_background,
)
from acodwa_env.perception.render import Renderer
from acodwa_env.perception.scene import merge_rectangles
from acodwa_env.perception.templates import TemplateSet, contact_points

OPEN = parse_ascii("\n".join(["." * 20] * 20), name="open20")
POSE = (2.0, 10.0, 0.0)


@pytest.fixture(scope="module")
def perception() -> Perception:
    return Perception(OPEN, {"noise_std": 2.0})


def test_import_does_not_load_cv2():
    code = "import sys, acodwa_env.perception; assert 'cv2' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_eq2_matches_projection():
    cam = PinholeCamera(CameraConfig())
    for d in (1.5, 3.0, 6.0):
        uv, front = cam.project([[d + cam.config.mount_forward, 0.4, 0.0]])
        assert front[0]
        back = cam.ground_point(uv[0, 0], uv[0, 1])
        assert np.allclose(back, [d + cam.config.mount_forward, 0.4], atol=1e-9)
        # the printed eq (2) with h = v - c_y gives the forward distance from the camera
        h = uv[0, 1] - cam.cy
        ta = math.tan(cam.alpha)
        assert math.isclose(cam.H * (cam.f - h * ta) / (cam.f * ta + h), d, rel_tol=1e-9)


def test_rendered_floor_matches_geometry():
    r = Renderer(OPEN, CameraConfig(blur_sigma=0.0, noise_std=0.0), walls=False)
    obj = make_object("robot", POSE[0] + 4.0, POSE[1], 0.0)
    mask = r.render(POSE, [obj]).object_mask == 0
    rows, _ = np.nonzero(mask)
    v_b = rows.max() + 0.5
    # nearest face of the box is 0.35 m before its centre
    d = float(r.camera.ground_distance(v_b)) + r.config.mount_forward
    assert abs(d - (4.0 - 0.35)) < 0.12


def test_merge_rectangles_covers_occupied():
    occ = load_layout("paper_30x30").grid.occupied
    rects = merge_rectangles(occ)
    cover = np.zeros_like(occ)
    for x0, y0, x1, y1 in rects:
        assert not cover[y0:y1, x0:x1].any()
        cover[y0:y1, x0:x1] = True
    assert (cover == occ).all() and len(rects) == 28


def test_gamma_on_constant_images():
    img = np.full((10, 10), 64, np.uint8)
    out = gamma_correct(img, 2.0, 0.5)
    assert np.allclose(out, 255 * 2.0 * (64 / 255) ** 0.5, rtol=1e-5)
    frame = np.clip(255 * (1.5 * np.linspace(0.05, 0.6, 400)) ** 1.25, 0, 255)
    bg = np.linspace(0.05, 0.6, 400) * 255
    photo = fit_photometric(
        frame.reshape(20, 20).astype(np.uint8), bg.reshape(20, 20).astype(np.uint8),
        stride=1, spatial=False,
    )  # fmt: skip
    assert abs(photo.gamma - 0.8) < 0.05
    assert abs(math.exp(photo.c0) - 1.5**-1) < 0.05


def test_denoise_and_equalize():
    rng = np.random.default_rng(0)
    flat = np.full((40, 40), 100, np.uint8)
    noisy = np.clip(flat + rng.normal(0, 10, flat.shape), 0, 255).astype(np.uint8)
    assert denoise(noisy).std() < 0.5 * noisy.std()
    ramp = np.tile(np.arange(60, 120, dtype=np.uint8), (10, 1))
    eq = equalize(ramp)
    assert eq.min() < 10 and eq.max() > 245


def test_background_subtraction_finds_inserted_object():
    bg = np.full((30, 40), 120, np.uint8)
    frame = bg.copy()
    frame[10:20, 5:15] = 30
    z = subtract_background(frame, bg, 20.0)
    assert (z[10:20, 5:15] == 255).all() and z.sum() == 255 * 100


def test_segmentation_isolates_object_and_no_obstacle_frame(perception):
    rng = np.random.default_rng(1)
    obj = make_object("cart", POSE[0] + 4.0, POSE[1] + 0.5, 0.4)
    fr = perception.render(POSE, [obj], rng, LightingConfig(gain=1.3, response_gamma=1.1))
    seg = segment(fr.image, fr.expected, perception.pipeline_config)
    assert len(seg.blobs) == 1
    truth = fr.object_mask == 0
    got = seg.mask > 0
    iou = (truth & got).sum() / (truth | got).sum()
    assert iou > 0.85
    empty = perception.render(POSE, [], rng, LightingConfig(gain=0.7))
    assert perception.detect(empty.image, POSE) == []


@pytest.mark.parametrize("cls", ["robot", "worker", "cart"])
def test_classification_and_position(perception, cls):
    rng = np.random.default_rng(2)
    truth = make_object(cls, POSE[0] + 3.5, POSE[1] - 0.6, 0.7)
    dets = perception.observe(POSE, [truth], rng)
    assert len(dets) == 1
    d = dets[0]
    assert d.class_name == cls and d.confidence > perception.pipeline_config.zeta0
    assert math.hypot(d.x - truth[0], d.y - truth[1]) < 0.3
    assert abs(d.bearing - math.atan2(-0.6, 3.5)) < 0.05


def test_contact_points_on_flat_box(perception):
    fr = perception.render(POSE, [make_object("robot", POSE[0] + 5.0, POSE[1], 0.0)])
    seg = segment(fr.image, fr.expected, perception.pipeline_config)
    pts = contact_points(seg.blobs[0], perception.camera)
    assert abs(pts[:, 0].mean() - 4.65) < 0.15


def test_encoding_layout():
    dets = [
        Detection(0, 0, "worker", 0.9, 3.0, 0.5),
        Detection(0, 0, "robot", 0.8, 1.0, -0.2),
        Detection(0, 0, "cart", 0.8, 20.0, 0.0),
    ]
    enc = encode_detections(dets, n_slots=3, max_range=8.0)
    assert enc.shape == (3, len(OBS_COLUMNS)) and enc.dtype == np.float32
    assert enc[0].tolist() == pytest.approx([1.0, -0.2, 1, 0, 0, 1])
    assert enc[1].tolist() == pytest.approx([3.0, 0.5, 0, 1, 0, 1])
    assert (enc[2] == 0).all()
    low, high = observation_bounds(3, 8.0)
    assert (enc >= low).all() and (enc <= high).all()


def test_bad_frames(perception):
    with pytest.raises(FrameError, match="shape"):
        check_frame(np.zeros((100, 100), np.uint8), (240, 320))
    with pytest.raises(FrameError, match="dtype"):
        perception.detect(np.zeros((240, 320), np.float32), POSE)
    with pytest.raises(FrameError, match="numpy"):
        check_frame([[0]], (1, 1))


def test_bad_configs():
    with pytest.raises(ConfigError, match="unknown key"):
        make_config(CameraConfig, {"focal": 300})
    with pytest.raises(ConfigError, match="tilt"):
        make_config(CameraConfig, {"tilt": 2.0})
    with pytest.raises(ConfigError, match="hfov"):
        make_config(CameraConfig, {"focal_px": 300, "hfov": 1.0})
    with pytest.raises(ConfigError, match="odd"):
        make_config(PipelineConfig, {"median_ksize": 4})
    with pytest.raises(ConfigError, match="class"):
        Renderer(OPEN, CameraConfig()).render(POSE, [(1, 1, 0, 1, 1, 1, "forklift")])
    with pytest.raises(ConfigError, match="pose"):
        Renderer(OPEN, CameraConfig()).render((1.0, math.nan, 0.0))


def test_empty_template_set():
    with pytest.raises(ConfigError, match="empty"):
        TemplateSet(("robot",), np.zeros((0, 4), np.float32), np.zeros(0, np.int64), np.zeros(1))
    with pytest.raises(ConfigError, match="TemplateSet"):
        Perception(OPEN, templates=[])


def test_frame_error_is_in_project_hierarchy():
    from acodwa_env.errors import AcodwaError

    assert issubclass(FrameError, AcodwaError) and issubclass(FrameError, ValueError)
    with pytest.raises(AcodwaError):
        check_frame(np.zeros((2, 2), np.float32), (2, 2))


def test_merged_blob_is_split(perception):
    # a worker standing behind a robot: their silhouettes touch in the image (one blob)
    objs = [
        make_object("robot", POSE[0] + 2.8, POSE[1], 0.3),
        make_object("worker", POSE[0] + 6.5, POSE[1] + 0.1, 0.0),
    ]
    fr = perception.render(POSE, objs, np.random.default_rng(3), LightingConfig(shadows=False))
    dets, seg = perception.detect_stages(fr.image, POSE)
    assert len(seg.blobs) == 1
    got = sorted(d.class_name for d in dets)
    assert got == ["robot", "worker"]
    for o in objs:
        assert min(math.hypot(d.x - o[0], d.y - o[1]) for d in dets) < 0.75


def test_off_centre_worker_position(perception):
    # near the image edge the tilted camera makes upright obstacles lean; the level-view
    # contact analysis keeps the range right
    truth = make_object("worker", POSE[0] + 4.5, POSE[1] + 2.2, 0.0)
    dets = perception.observe(POSE, [truth], np.random.default_rng(4))
    assert len(dets) == 1 and dets[0].class_name == "worker"
    assert math.hypot(dets[0].x - truth[0], dets[0].y - truth[1]) < 0.3


def test_expected_view_cache(perception):
    a = perception.expected(POSE)
    assert perception.expected(POSE) is a
    perception.clear_cache()
    b = perception.expected(POSE)
    assert b is not a and np.array_equal(a[0], b[0])


# --------------------------------------------------------------------------- compiled kernels
# Each compiled stage is compared with the numpy implementation it replaced (method="reference").

PAPER_POSES = [
    (1.5, 25.0, 0.0),
    (4.5, 4.5, 0.8),
    (15.5, 15.5, -2.4),
    (28.5, 1.5, 2.0),
    (0.5, 29.5, -0.3),
    (12.3, 20.7, math.pi),
]


@pytest.fixture(scope="module")
def paper_renderer() -> Renderer:
    return Renderer(load_layout("paper_30x30"), CameraConfig(noise_std=3.0, blur_sigma=0.6))


@pytest.mark.parametrize("pose", PAPER_POSES)
def test_static_kernel_matches_reference_bit_for_bit(paper_renderer, pose):
    r = paper_renderer
    a = r._static_view_kernel(pose, True)
    b = r._static_view_reference(pose)
    lean = r._static_view_kernel(pose, False)
    for st in (a, lean):
        assert np.array_equal(st.image, b.image)  # level-view radiance, float32
        assert np.array_equal(st.floor, b.floor)
    for name in ("depth", "label", "top", "t_in", "nx", "ny", "fu"):
        assert np.array_equal(getattr(a.cast, name), getattr(b.cast, name)), name
    for u, v in zip(a.floor_points(), b.floor_points(), strict=True):
        assert np.array_equal(u, v)
    # the warp is bit-exact with cv2.remap: the expected view and its floor mask are equal
    view, floor = r.expected(pose)
    view_ref, floor_ref = r.expected(pose, method="reference")
    assert np.array_equal(view, view_ref) and np.array_equal(floor, floor_ref)


def test_rendered_frames_match_reference(paper_renderer):
    r = paper_renderer
    pose = (1.5, 25.0, 0.0)
    objs = [make_object("robot", 3.8, 24.2, 0.4), make_object("worker", 6.0, 25.5, 0.0)]
    light = LightingConfig(gain=1.2, gradient=0.1, shadow_strength=0.5)
    a = r.render(pose, objs, lighting=light, rng=np.random.default_rng(0))
    b = r.render(pose, objs, lighting=light, rng=np.random.default_rng(0), method="reference")
    for name in ("image", "expected", "object_mask"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_expected_view_of_empty_frame_matches_its_static_part(paper_renderer):
    # the expected view (eq 7's B) is the frame without dynamic objects under nominal light
    r = paper_renderer
    for pose in PAPER_POSES[:3]:
        fr = r.render(pose, [], lighting=LightingConfig(shadows=False))
        assert np.array_equal(fr.image, fr.expected)
        assert np.array_equal(r.expected(pose)[0], fr.expected)


def test_exact_median_kernel():
    from acodwa_env.perception.kernels import median

    rng = np.random.default_rng(0)
    for t in range(400):
        n = int(rng.integers(1, 40)) if t % 2 else int(rng.integers(2000, 12000))
        x = [
            rng.normal(size=n),
            np.round(rng.normal(size=n), 1),
            np.abs(rng.standard_cauchy(n)),
            np.full(n, 3.0),
            np.sort(rng.normal(size=n)),
        ][t % 5]
        assert median(np.concatenate([x, [1e9, -1e9]]), n, np.empty(n)) == np.median(x)


def test_fit_photometric_kernel_matches_reference(perception):
    from acodwa_env.perception.pipeline import fit_photometric_reference

    rng = np.random.default_rng(5)
    objs = [make_object("cart", POSE[0] + 4.0, POSE[1] + 0.5, 0.4)]
    for light in (LightingConfig(gain=1.3, response_gamma=1.2, gradient=0.2), LightingConfig()):
        fr = perception.render(POSE, objs, rng, light)
        den, bg = denoise(fr.image), denoise(fr.expected)
        for spatial in (True, False):
            a = fit_photometric(den, bg, spatial=spatial)
            b = fit_photometric_reference(den, bg, spatial=spatial)
            assert abs(a.gamma - b.gamma) < 1e-5 and abs(a.c0 - b.c0) < 1e-5
            assert np.allclose(a.quad, b.quad, atol=1e-5) and len(a.quad) == len(b.quad)
            assert abs(a.sigma - b.sigma) < 1e-3
    flat = np.full((30, 30), 3, np.uint8)  # too few usable pixels: identity, std of f - B
    a, b = fit_photometric(flat, flat + 1), fit_photometric_reference(flat, flat + 1)
    assert (a.gamma, a.c0, a.quad) == (b.gamma, b.c0, b.quad) == (1.0, 0.0, ())
    assert abs(a.sigma - b.sigma) < 1e-9


def test_segment_kernels_match_reference(perception):
    from acodwa_env.perception.pipeline import segment_reference

    rng = np.random.default_rng(6)
    objs = [
        make_object("robot", POSE[0] + 3.0, POSE[1] - 0.8, 0.3),
        make_object("worker", POSE[0] + 5.0, POSE[1] + 1.0, 0.0),
    ]
    light = LightingConfig(gain=0.8, response_gamma=1.1, shadow_strength=0.6, light_elevation=0.7)
    fr = perception.render(POSE, objs, rng, light)
    exp, floor, bg = perception.expected(POSE)
    a = segment(fr.image, exp, perception.pipeline_config, floor, bg)
    b = segment_reference(fr.image, exp, perception.pipeline_config, floor, bg)
    assert abs(a.delta - b.delta) < 1e-3
    assert np.abs(a.calibrated - b.calibrated).max() < 1e-2
    assert np.array_equal(a.foreground, b.foreground)
    assert b.shade.any()  # the frame has cast shadows to remove
    assert (a.shade != b.shade).mean() < 1e-3  # window statistics: float64 sums vs float32
    assert (a.mask != b.mask).mean() < 1e-3
    assert [(x.x, x.y, x.w, x.h) for x in a.blobs] == [(x.x, x.y, x.w, x.h) for x in b.blobs]


def test_blob_kernels_match_reference(perception):
    from acodwa_env.perception import templates as tp

    objs = [
        make_object("robot", POSE[0] + 2.8, POSE[1], 0.3),
        make_object("worker", POSE[0] + 6.5, POSE[1] + 0.1, 0.0),
        make_object("cart", POSE[0] + 4.0, POSE[1] - 1.5, 1.0),
    ]
    fr = perception.render(POSE, objs, np.random.default_rng(3), LightingConfig(shadows=False))
    seg = segment(fr.image, *perception.expected(POSE)[:1], perception.pipeline_config)
    ref = Perception(OPEN, {"noise_std": 2.0}, templates=perception.templates, method="reference")
    cam = perception.camera
    blobs = list(seg.blobs)
    for blob in seg.blobs:
        cuts, cuts_ref = perception._cuts(blob), ref._cuts(blob)
        assert len(cuts) == len(cuts_ref) > 0
        for (a, b, s), (a2, b2, s2) in zip(cuts, cuts_ref, strict=True):
            assert s == s2
            for u, v in ((a, a2), (b, b2)):
                assert (u.x, u.y, u.w, u.h, u.area) == (v.x, v.y, v.w, v.h, v.area)
                assert np.array_equal(u.mask, v.mask) and np.array_equal(u.contour, v.contour)
            blobs += [a, b]
    n_feat = 0
    for blob in blobs:
        p, q = tp.level_profile(blob, cam), tp.level_profile_reference(blob, cam)
        for name in ("ul", "v_low", "v_high", "bottom", "top", "count"):
            assert np.array_equal(getattr(p, name), getattr(q, name)), name
        assert p.col0 == q.col0
        c, c2 = tp.contact_points(blob, cam, p), tp.contact_points_reference(blob, cam, q)
        assert np.array_equal(c, c2)
        f, f2 = (
            tp.edge_feature(seg.denoised, blob, cam, 2.0, p),
            tp.edge_feature_reference(seg.denoised, blob, cam, 2.0, q),
        )
        assert (f is None) == (f2 is None)  # None: no ground contact below the horizon
        if f is None:
            continue
        n_feat += 1
        assert float(f @ f2) / float(np.linalg.norm(f) * np.linalg.norm(f2)) > 0.999
    assert n_feat >= 4


def test_reference_method_gives_the_same_detections(perception):
    ref = Perception(OPEN, {"noise_std": 2.0}, templates=perception.templates, method="reference")
    objs = [
        make_object("robot", POSE[0] + 2.8, POSE[1], 0.3),
        make_object("worker", POSE[0] + 6.5, POSE[1] + 0.1, 0.0),
    ]
    fr = perception.render(POSE, objs, np.random.default_rng(3), LightingConfig())
    timings: dict[str, float] = {}
    dets, _ = perception.detect_stages(fr.image, POSE, timings=timings)
    assert set(timings) == {"expected", "segment", "interpret"}
    assert all(t >= 0 for t in timings.values())
    dets_ref = ref.detect(fr.image, POSE)
    assert len(dets) == len(dets_ref) == 2
    for a, b in zip(dets, dets_ref, strict=True):
        assert a.class_name == b.class_name and abs(a.confidence - b.confidence) < 1e-3
        assert math.hypot(a.x - b.x, a.y - b.y) < 1e-3
    with pytest.raises(ConfigError, match="method"):
        Perception(OPEN, templates=perception.templates, method="fast")


def test_detect_restores_opencv_threads(perception):
    import cv2

    prev = cv2.getNumThreads()
    try:
        cv2.setNumThreads(2)
        fr = perception.render(POSE, [make_object("robot", POSE[0] + 3.0, POSE[1], 0.0)])
        assert len(perception.detect(fr.image, POSE)) == 1
        assert cv2.getNumThreads() == 2
    finally:
        cv2.setNumThreads(prev)
