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
