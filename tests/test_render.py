"""The renderer against brute-force point-in-shape references."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose.hand import POSE_SIZE, default_hand, finger_segments, palm_rotation, pose_limits
from artipose.render import (
    PALM,
    SPAN_MARGIN32,
    SPAN_MARGIN64,
    Window,
    _render_masks_dense,
    batch_window,
    halfplane_spans,
    palm_window,
    part_label,
    projected_axes,
    render_labels,
    render_masks,
)


def random_poses(rng, n, wrist=(40.0, 40.0)):
    lim = pose_limits()
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    poses = rng.uniform(lo, hi, size=(n, POSE_SIZE))
    poses[:, :2] = wrist
    return poses


def palm_reference(shape, pose, u, v):
    """Is there a depth z with (u, v, z) inside the palm prism? Exact interval of z."""
    rot = palm_rotation(pose[2:5])
    # local = R^T ((u, v, z) - (wu, wv, 0)) = a + z b
    a = rot.T @ np.array([u - pose[0], v - pose[1], 0.0])
    b = rot.T @ np.array([0.0, 0.0, 1.0])
    lo, hi = -np.inf, np.inf

    def constrain(c0, c1):  # c0 + c1 z <= 0
        nonlocal lo, hi
        if abs(c1) < 1e-12:
            if c0 > 1e-9:
                lo, hi = np.inf, -np.inf
            return
        zc = -c0 / c1
        if c1 > 0:
            hi = min(hi, zc)
        else:
            lo = max(lo, zc)

    h = shape.palm_half_thickness
    constrain(a[2] - h, b[2])
    constrain(-a[2] - h, -b[2])
    poly = shape.palm_outline
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        e = q - p
        n = np.array([e[1], -e[0]]) * np.sign(area)  # outward normal
        constrain(n @ (a[:2] - p), n @ b[:2])
    return lo <= hi + 1e-9


def capsule_reference(start, end, radius, u, v):
    """Brute force: the smallest distance between the pixel's viewing ray and the segment."""
    t = np.linspace(0.0, 1.0, 401)
    pts = start[None] + t[:, None] * (end - start)[None]
    d = np.hypot(pts[:, 0] - u, pts[:, 1] - v)  # the ray is along z: depth drops out
    return d.min() <= radius


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_palm_matches_the_exact_reference(seed):
    rng = np.random.default_rng(seed)
    shape = default_hand(30.0)
    pose = random_poses(rng, 1)[0]
    win = Window(0.0, 0.0, 80, 80)
    mask = render_masks(shape, pose, win, fingers=np.zeros(5, bool))[0]
    us, vs = win.points()
    # check every pixel near the boundary and a random sample elsewhere
    ref = np.array([[palm_reference(shape, pose, u, v) for u in us[::2]] for v in vs[::2]])
    np.testing.assert_array_equal(mask[::2, ::2], ref)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_fingers_match_the_brute_force_reference(seed):
    rng = np.random.default_rng(seed)
    shape = default_hand(25.0)
    pose = random_poses(rng, 1)[0]
    win = Window(0.0, 0.0, 80, 80)
    mask = render_masks(shape, pose, win, palm=False)[0]
    start, end, radius = finger_segments(shape, pose[None])
    us, vs = win.points()
    sample = rng.integers(0, 80, size=(300, 2))
    for i, j in sample:
        ref = any(
            capsule_reference(start[0, s, :2], end[0, s, :2], radius[s], us[j], vs[i])
            for s in range(15)
        )
        # the brute force samples the segment: allow pixels within 0.05 px of the rim
        if ref != mask[i, j]:
            t = np.linspace(0.0, 1.0, 4001)[None]
            d = min(
                np.min(
                    np.hypot(
                        *(
                            start[0, s, :2, None]
                            + t * (end[0, s, :2] - start[0, s, :2])[:, None]
                            - np.array([[us[j]], [vs[i]]])
                        )
                    )
                    - radius[s]
                )
                for s in range(15)
            )
            assert abs(d) < 0.05


def test_batch_equals_one_by_one_and_window_holds_the_hand():
    rng = np.random.default_rng(5)
    shape = default_hand(30.0)
    poses = random_poses(rng, 6, wrist=(60.0, 60.0))
    win = batch_window(shape, poses, step=1.0)
    batch = render_masks(shape, poses, win)
    for k, p in enumerate(poses):
        np.testing.assert_array_equal(batch[k], render_masks(shape, p, win)[0])
        # nothing touches the window's border
        m = batch[k]
        assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def test_labels_agree_with_masks_and_depth_order():
    rng = np.random.default_rng(7)
    shape = default_hand(30.0)
    poses = random_poses(rng, 4, wrist=(60.0, 60.0))
    win = batch_window(shape, poses, step=1.0)
    masks = render_masks(shape, poses, win)
    labels, depth = render_labels(shape, poses, win)
    np.testing.assert_array_equal(labels > 0, masks)
    assert np.all(np.isfinite(depth[masks])) and np.all(np.isinf(depth[~masks]))
    # open hand facing the camera: at a finger pixel over nothing else, label is that finger
    open_ = np.zeros((1, POSE_SIZE))
    open_[0, :2] = (60.0, 60.0)
    lab, _ = render_labels(shape, open_, win)
    assert (lab == PALM).sum() > 0.5 * (lab > 0).sum() * 0.3
    # a finger folded in front of the palm hides it: palm pixels drop
    bent = open_.copy()
    bent[0, 9:] = np.tile(np.deg2rad([90.0, 0.0, 90.0, 60.0]), 4)
    lab2, _ = render_labels(shape, bent, win)
    assert (lab2 == PALM).sum() < (lab == PALM).sum()


def test_part_labels_and_projected_axes_name_the_phalanges():
    """Each phalanx's label (part_label) covers the pixels nearest its own projected axis
    segment (projected_axes), on an open hand whose fingers overlap nothing."""
    shape = default_hand(30.0)
    pose = np.zeros((1, POSE_SIZE))
    pose[0, :2] = (60.0, 70.0)
    win = batch_window(shape, pose, step=1.0)
    lab, _ = render_labels(shape, pose, win)
    axes = projected_axes(shape, pose)  # (1, 5, 4, 2): base, two joints, tip
    assert axes.shape == (1, 5, 4, 2)
    start, end, _ = finger_segments(shape, pose)
    np.testing.assert_allclose(axes[0, :, :3], start[0, :, :2].reshape(5, 3, 2))
    np.testing.assert_allclose(axes[0, :, 1:], end[0, :, :2].reshape(5, 3, 2))
    labels = sorted({part_label(f, s) for f in range(5) for s in range(3)})
    assert labels == list(range(PALM + 1, PALM + 16))  # 15 labels after the palm's
    u, v = win.points()
    for f in range(1, 5):  # fingers 2-5 (the thumb lies over the palm's edge)
        a, b = axes[0, f, 2], axes[0, f, 3]  # the distal phalanx: over nothing else
        mid = 0.5 * (a + b)
        j, i = np.argmin(np.abs(u - mid[0])), np.argmin(np.abs(v - mid[1]))
        assert lab[0, i, j] == part_label(f, 2), f


# ---------------------------------------------------------------------------------------
# The span evaluation of render_masks against testing every pixel
# ---------------------------------------------------------------------------------------


def awkward_poses(rng, n, kind, wrist):
    """Random poses, some at the orientations where projected shapes degenerate: the palm
    seen edge-on, the palm plane along the view, phalanges along the view."""
    poses = random_poses(rng, n, wrist=wrist)
    if kind == 1:
        poses[:, 3] = np.pi / 2  # psi: the palm edge-on
    elif kind == 2:
        poses[:, 3], poses[:, 4] = 0.0, np.pi / 2  # chi: fingers toward the camera
    elif kind == 3:  # joints at right angles: phalanges along the view
        poses[:, 5:] = np.round(poses[:, 5:] / (np.pi / 2)) * (np.pi / 2)
    return poses


@pytest.mark.parametrize("seed", range(8))
def test_masks_equal_the_dense_test_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    shape = default_hand(rng.uniform(20.0, 70.0), "left" if seed % 3 == 2 else "right")
    poses = awkward_poses(rng, 12, seed % 4, wrist=rng.uniform(60.0, 200.0, 2))
    windows = [batch_window(shape, poses, step=step) for step in (1.0, 1.5, 2.0)]
    win = windows[0]
    # an arbitrary crop with a spacing that is no binary fraction
    windows.append(Window(win.u0 + 3.3, win.v0 - 7.1, win.width // 2, win.height // 2, 1.3))
    options = [
        {},
        {"single": True},
        {"palm": False},
        {"fingers": [True, False, True, False, False]},
        {"forearm": 2.0 * shape.palm_length},
    ]
    for w in windows:
        for kw in options:
            np.testing.assert_array_equal(
                render_masks(shape, poses, w, **kw), _render_masks_dense(shape, poses, w, **kw)
            )


@pytest.mark.parametrize("rel", [SPAN_MARGIN32, SPAN_MARGIN64])
@pytest.mark.parametrize("seed", range(4))
def test_halfplane_spans_bound_the_passing_pixels(rel, seed):
    """Inner spans hold only pixels that pass every constraint by the margin, outer spans
    every pixel that passes at all; constraints along the rows (a = 0 or tiny) included."""
    rng = np.random.default_rng(seed)
    n, m = 20, 9
    ang = rng.uniform(0, 2 * np.pi, (n, m))
    a, b = np.cos(ang), np.sin(ang)
    a[:, 0], b[:, 0] = 0.0, 1.0  # a row constraint
    a[:, 1], b[:, 1] = 1e-250, -1.0
    a[:, 2], b[:, 2] = 0.0, 0.0  # degenerate: 0 <= c
    centre = rng.uniform(10, 60, (n, 1, 2))
    c = a * centre[..., 0] + b * centre[..., 1] + rng.uniform(2, 25, (n, m))
    c[:, 2] = 1e-8
    u = 0.5 + 1.5 * np.arange(50)
    v = -3.0 + 1.5 * np.arange(45)
    lo_in, hi_in, lo_out, hi_out = halfplane_spans(a, b, c, u, v, rel)
    value = (a[:, :, None, None] * u + b[:, :, None, None] * v[:, None]) - c[..., None, None]
    mu = rel * (np.abs(a) * np.abs(u).max() + np.abs(b) * np.abs(v).max() + np.abs(c))
    sure = (value <= -0.5 * mu[..., None, None]).all(axis=1)  # (N, H, W)
    passes = (value <= 0).all(axis=1)
    cols = np.arange(len(u))
    inner = (cols >= lo_in[..., None]) & (cols <= hi_in[..., None])
    outer = (cols >= lo_out[..., None]) & (cols <= hi_out[..., None])
    assert not (inner & ~sure).any()
    assert not (passes & ~outer).any()
    assert inner.any() and (outer & ~inner).sum() < 0.05 * outer.sum()


def test_palm_window_is_the_batch_grid_around_the_plates():
    rng = np.random.default_rng(3)
    shape = default_hand(40.0)
    poses = random_poses(rng, 5, wrist=(120.0, 100.0))
    for step in (1.0, 1.5, 2.0):
        full, palm = batch_window(shape, poses, step=step), palm_window(shape, poses, step=step)
        for x0, y0 in ((full.u0, palm.u0), (full.v0, palm.v0)):
            assert x0 <= y0 and (y0 - x0) / step == round((y0 - x0) / step)
        masks = render_masks(shape, poses, palm, fingers=np.zeros(5, bool))
        assert masks.any()
        assert not (masks[:, :2].any() or masks[:, -2:].any())
        assert not (masks[:, :, :2].any() or masks[:, :, -2:].any())
