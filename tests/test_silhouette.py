"""Protrusion features and the wrist (thesis sec. 2.3) on hand masks drawn with known geometry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from skimage.draw import disk, polygon

from artipose.silhouette import (
    FeatureConfig,
    Features,
    SilhouetteError,
    clean_mask,
    close_border_gap,
    extract_features,
)

SHAPE = (240, 320)  # (H, W)

# Hand drawn in a local frame: x to the right, y up, palm centre at the origin, px at scale 1.
PALM = np.array(
    [(-32, -45), (32, -45), (40, -20), (40, 38), (36, 45), (-36, 45), (-40, 38), (-40, -20)],
    dtype=float,
)
ARM_HALF = 22.0  # the palm's bottom edge (y = -45) is 64 px wide: the wrist line
# name: (where the finger's axis meets the palm edge (x, y), tilt toward -x in deg,
#        width, length from the palm edge to the fingertip)
FINGERS = {
    "thumb": ((-40.0, -2.0), 50.0, 17.0, 44.0),
    "index": ((-27.0, 45.0), 14.0, 14.0, 52.0),
    "middle": ((-9.0, 45.0), 4.0, 15.0, 60.0),
    "ring": ((9.0, 45.0), -6.0, 14.0, 55.0),
    "little": ((27.0, 45.0), -16.0, 12.0, 42.0),
}


class Hand:
    """A drawn hand: its mask and the true fingertips, finger bases and wrist, all (u, v)."""

    def __init__(
        self,
        scale: float = 1.0,
        angle: float = 0.0,
        fingers: tuple[str, ...] = tuple(FINGERS),
        centre: tuple[float, float] | None = None,
        arm: bool = True,
        shape: tuple[int, int] = SHAPE,
    ) -> None:
        if centre is None:  # keeps the whole hand in the frame at every scale
            centre = (shape[1] / 2, 20.0 + 105.0 * scale)
        self.scale = scale
        a = np.radians(angle)
        self._rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        self._centre = np.asarray(centre, dtype=float)
        self.mask = np.zeros(shape, dtype=bool)
        self._fill(PALM)
        if arm:
            self._fill([(-ARM_HALF, -40), (ARM_HALF, -40), (ARM_HALF, -600), (-ARM_HALF, -600)])
        self.tips, self.bases, self.widths = {}, {}, {}
        for name in fingers:
            (bx, by), tilt, width, length = FINGERS[name]
            d = np.array([-np.sin(np.radians(tilt)), np.cos(np.radians(tilt))])
            n = np.array([d[1], -d[0]])
            r = width / 2
            base = np.array([bx, by])
            start, tip_centre = base - 10 * d, base + (length - r) * d
            self._fill([start + r * n, tip_centre + r * n, tip_centre - r * n, start - r * n])
            u, v = self.uv(tip_centre)[0]
            self.mask[disk((v, u), r * scale, shape=shape)] = True
            self.tips[name] = self.uv(base + length * d)[0]
            self.bases[name] = self.uv(base)[0]
            self.widths[name] = width * scale
        self.wrist = self.uv((0.0, -45.0))[0]
        down = self.uv((0.0, -46.0))[0] - self.wrist
        self.arm_direction = down / np.linalg.norm(down)  # from the wrist toward the border

    def uv(self, xy) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, dtype=float)) * self.scale
        return self._centre + (self._rot @ np.stack([xy[:, 0], -xy[:, 1]])).T

    def _fill(self, xy) -> None:
        uv = self.uv(xy)
        self.mask[polygon(uv[:, 1], uv[:, 0], self.mask.shape)] = True


def jitter(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``mask`` with its boundary moved by about ±1 px: a noisy signed distance, thresholded."""
    signed = ndimage.distance_transform_edt(mask) - ndimage.distance_transform_edt(~mask)
    smooth = ndimage.gaussian_filter(rng.standard_normal(mask.shape), 2.0)
    noise = 0.7 * smooth / smooth.std() + rng.uniform(-0.7, 0.7, mask.shape)
    return signed + noise > 0.5


def check_invariants(f: Features, mask: np.ndarray) -> None:
    """Properties every result has, whatever the picture."""
    assert f.mask.shape == f.skeleton.shape == mask.shape
    assert f.mask.dtype == f.skeleton.dtype == np.bool_
    assert not np.any(f.skeleton & ~f.mask)
    h, w = mask.shape
    for p in (*f.protrusions, *([f.arm] if f.arm is not None else [])):
        k = len(p.axis)
        assert p.axis.shape == (k, 2) and p.width.shape == (k,) and k >= 2
        np.testing.assert_array_equal(p.tip, p.axis[0])
        np.testing.assert_array_equal(p.base, p.axis[-1])
        seg = np.diff(p.axis, axis=0)
        assert p.length == pytest.approx(np.hypot(seg[:, 0], seg[:, 1]).sum())
        u, v = np.rint(p.axis).astype(int).T
        assert np.all((u >= 0) & (u < w) & (v >= 0) & (v < h))
        assert np.all(f.mask[v, u]), "the central axis leaves the silhouette"
        assert np.all(p.width >= 1)
    if f.wrist is not None:
        assert f.wrist.shape == (2,)
        u, v = np.rint(f.wrist).astype(int)
        assert f.skeleton[v, u], "the wrist is a skeleton point"
    if f.arm_direction is not None:
        assert np.linalg.norm(f.arm_direction) == pytest.approx(1.0)
    assert all("\n" not in note for note in f.notes)


def match(f: Features, hand: Hand) -> dict[str, object]:
    """Protrusions matched one-to-one to the drawn fingers by tip distance (asserts it exists)."""
    assert len(f.protrusions) == len(hand.tips)
    out = {}
    for name, tip in hand.tips.items():
        p = min(f.protrusions, key=lambda p, tip=tip: np.linalg.norm(p.tip - tip))
        assert not any(p is q for q in out.values()), f"two fingers share a protrusion ({name})"
        out[name] = p
    return out


def along_arm(f: Features, hand: Hand) -> tuple[float, float]:
    """Wrist error (px) along the arm (distance to the drawn wrist line) and across it."""
    e = f.wrist - hand.wrist
    d = hand.arm_direction
    return abs(float(e @ d)), abs(float(e @ np.array([-d[1], d[0]])))


def wrist_tolerance(hand: Hand) -> float:
    """How far (px) the wrist may lie from the drawn wrist line along the arm.

    On a hand drawn upright the cut lies on the line.  Turned by 30 degrees, the
    arm's skeleton bends toward the palm a few px before the line, the chord of
    eq. 2.2 tilts with it and reaches the palm's edge early: 4-6 px at scale 1.
    """
    return 0.15 * 2 * ARM_HALF * hand.scale + 1.5


@pytest.mark.parametrize("angle", [-30.0, 0.0, 30.0])
@pytest.mark.parametrize("scale", [0.8, 1.0, 1.2])
def test_open_hand_five_fingers(scale: float, angle: float) -> None:
    hand = Hand(scale, angle)
    f = extract_features(hand.mask)
    check_invariants(f, hand.mask)
    assert f.notes == () and f.blobs == 1
    for name, p in match(f, hand).items():
        assert np.linalg.norm(p.tip - hand.tips[name]) <= 4.0, name
        # the cut comes where the first side of the width chord enters the palm: within
        # half a finger width of where the finger's axis crosses the palm edge
        assert np.linalg.norm(p.base - hand.bases[name]) <= 0.5 * hand.widths[name] + 3.0, name
        true_length = np.linalg.norm(hand.tips[name] - hand.bases[name])
        assert p.length == pytest.approx(true_length, abs=0.5 * hand.widths[name] + 4.0)
        assert np.median(p.width) == pytest.approx(hand.widths[name], abs=2.5)
    assert not f.wrist_from_fallback
    along, across = along_arm(f, hand)
    assert along <= wrist_tolerance(hand) and across <= ARM_HALF * scale
    assert f.arm is not None and f.arm_direction is not None
    np.testing.assert_array_equal(f.arm.base, f.wrist)
    assert f.arm.tip[1] >= SHAPE[0] - 3  # the arm's end is on the bottom border
    assert f.arm_direction @ hand.arm_direction > np.cos(np.radians(10))


@pytest.mark.parametrize("angle", [-30.0, 0.0, 30.0])
@pytest.mark.parametrize(
    "fingers",
    [("thumb", "index", "little"), ("index", "middle", "ring"), ("thumb", "middle", "little")],
)
def test_folded_fingers_are_absent(fingers: tuple[str, ...], angle: float) -> None:
    hand = Hand(1.0, angle, fingers)
    f = extract_features(hand.mask)
    check_invariants(f, hand.mask)
    for name, p in match(f, hand).items():  # exactly the three drawn fingers
        assert np.linalg.norm(p.tip - hand.tips[name]) <= 4.0, name
    assert not f.wrist_from_fallback and along_arm(f, hand)[0] <= wrist_tolerance(hand)


@pytest.mark.parametrize("tilt", [0.0, 25.0])
@pytest.mark.parametrize("width", [8, 12, 16, 22])
def test_cut_lies_at_the_palm_edge(width: int, tilt: float) -> None:
    mask = np.zeros(SHAPE, dtype=bool)
    mask[120:200, 100:220] = True  # palm; its top edge is the row v = 119.5
    mask[199:, 135:185] = True  # arm
    t = np.radians(tilt)
    d, n = np.array([np.sin(t), -np.cos(t)]), np.array([np.cos(t), np.sin(t)])  # (u, v)
    root, tip = np.array([160.0, 130.0]), np.array([160.0, 119.5]) + 70.0 * d
    corners = np.array([root + n * width / 2, tip + n * width / 2, tip - n * width / 2])
    corners = np.vstack([corners, root - n * width / 2])
    mask[polygon(corners[:, 1], corners[:, 0], SHAPE)] = True  # a flat-ended finger
    f = extract_features(mask)
    check_invariants(f, mask)
    assert len(f.protrusions) == 1
    (p,) = f.protrusions
    assert abs(p.base[1] - 119.5) <= width / 2
    assert np.linalg.norm(p.tip - tip) <= 0.5 * width + 2  # a corner of the flat end at worst
    assert p.length == pytest.approx(70.0, abs=width / 2 + 3)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    ("scale", "angle", "fingers"),
    [
        (1.0, -30.0, tuple(FINGERS)),
        (0.8, 30.0, tuple(FINGERS)),
        (1.2, 0.0, ("thumb", "ring")),
        (1.0, 0.0, ()),  # a fist: noise must not grow fingers from the palm's corners
    ],
)
def test_boundary_noise_does_not_change_the_features(
    scale: float, angle: float, fingers: tuple[str, ...], seed: int
) -> None:
    hand = Hand(scale, angle, fingers)
    noisy = jitter(hand.mask, np.random.default_rng(seed))
    assert 0 < np.count_nonzero(noisy ^ hand.mask) < 0.2 * np.count_nonzero(hand.mask)
    f = extract_features(noisy)
    check_invariants(f, noisy)
    for name, p in match(f, hand).items():  # the same fingers; tips move with the noise
        assert np.linalg.norm(p.tip - hand.tips[name]) <= 7.0, name
    assert not f.wrist_from_fallback and along_arm(f, hand)[0] <= wrist_tolerance(hand) + 2.0


def straight_arm_hand() -> np.ndarray:
    """Four fingers on a palm exactly as wide as the arm: the arm branch is never cut."""
    mask = np.zeros(SHAPE, dtype=bool)
    mask[90:, 125:195] = True
    for u in (132, 150, 168, 186):
        mask[35:95, u - 6 : u + 6] = True
    return mask


@pytest.mark.parametrize("previous", [(160.0, 150.0), (170.0, 120.0), (150.0, 230.0)])
def test_fallback_wrist_is_the_skeleton_point_nearest_the_previous_wrist(previous) -> None:
    mask = straight_arm_hand()
    f = extract_features(mask, previous_wrist=previous)
    check_invariants(f, mask)
    assert len(f.protrusions) == 4
    assert f.wrist_from_fallback
    v, u = np.nonzero(f.skeleton)
    d2 = (u - previous[0]) ** 2 + (v - previous[1]) ** 2
    assert np.sum((f.wrist - previous) ** 2) == pytest.approx(d2.min())
    assert any("previous wrist" in note for note in f.notes)
    assert f.arm is not None and f.arm_direction is not None
    assert f.arm_direction[1] > 0.9  # toward the bottom border


def test_fallback_without_previous_wrist_stays_on_the_arm() -> None:
    mask = straight_arm_hand()
    f = extract_features(mask)
    check_invariants(f, mask)
    assert f.wrist_from_fallback and f.wrist is not None and f.arm is not None
    assert np.min(np.linalg.norm(f.arm.axis - f.wrist, axis=1)) < 1e-9


def test_no_arm_uses_the_previous_wrist_or_gives_none() -> None:
    hand = Hand(1.0, 0.0, arm=False)
    f = extract_features(hand.mask)
    check_invariants(f, hand.mask)
    assert len(f.protrusions) == 5
    assert f.wrist is None and f.arm is None and f.arm_direction is None
    assert not f.wrist_from_fallback and any("no arm" in note for note in f.notes)
    g = extract_features(hand.mask, previous_wrist=hand.wrist)
    v, u = np.nonzero(g.skeleton)
    nearest = np.min(np.hypot(u - hand.wrist[0], v - hand.wrist[1]))
    assert g.wrist_from_fallback and np.linalg.norm(g.wrist - hand.wrist) == pytest.approx(nearest)
    assert g.arm is None and g.arm_direction is None


@pytest.mark.parametrize("angle", [-30.0, 0.0, 30.0])
@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_fist_has_no_protrusions_but_a_wrist(scale: float, angle: float) -> None:
    hand = Hand(scale, angle, fingers=())
    f = extract_features(hand.mask)
    check_invariants(f, hand.mask)
    assert f.protrusions == ()
    assert not f.wrist_from_fallback
    along, across = along_arm(f, hand)
    assert along <= wrist_tolerance(hand) and across <= ARM_HALF * scale


@pytest.mark.parametrize("mask", [np.zeros(SHAPE, bool), np.ones(SHAPE, bool)])
def test_bad_masks_raise_one_line_errors(mask: np.ndarray) -> None:
    with pytest.raises(SilhouetteError) as info:
        extract_features(mask)
    message = str(info.value)
    assert "\n" not in message
    assert ("no hand" in message) if not mask.any() else ("fills the frame" in message)
    assert isinstance(info.value, ValueError)


def test_too_small_a_blob_is_no_hand() -> None:
    mask = np.zeros(SHAPE, dtype=bool)
    mask[disk((100, 100), 6, shape=SHAPE)] = True
    with pytest.raises(SilhouetteError, match=r"^no hand: \d+ pixels"):
        extract_features(mask)
    with pytest.raises(SilhouetteError, match="no hand"):
        clean_mask(mask, min_area=500)


def test_two_blobs_keep_the_largest() -> None:
    hand = Hand(1.0, 0.0)
    mask = hand.mask.copy()
    mask[disk((40, 40), 12, shape=SHAPE)] = True
    f = extract_features(mask)
    check_invariants(f, mask)
    assert f.blobs == 2 and any("blobs" in note for note in f.notes)
    np.testing.assert_array_equal(f.mask, extract_features(hand.mask).mask)
    assert not f.mask[40, 40]
    assert len(match(f, hand)) == 5


def test_hand_touching_the_top_border_gives_a_note() -> None:
    hand = Hand(1.0, 0.0, centre=(160.0, 100.0))  # the middle finger leaves the frame
    assert hand.mask[0].any()
    f = extract_features(hand.mask)
    check_invariants(f, hand.mask)
    assert any("top border" in note for note in f.notes)
    assert len(f.protrusions) == 5
    assert f.arm is not None and f.arm.tip[1] >= SHAPE[0] - 3
    assert not f.wrist_from_fallback and along_arm(f, hand)[0] <= wrist_tolerance(hand)
    middle = min(f.protrusions, key=lambda p: np.linalg.norm(p.tip - hand.tips["middle"]))
    assert middle.tip[1] <= 2.0  # truncated by the border


@pytest.mark.parametrize("gap", [1, 2, 3])
@pytest.mark.parametrize("side", ["bottom", "left"])
def test_a_hand_stopping_short_of_the_border_is_extended_to_it(gap: int, side: str) -> None:
    """A dark edge of ``gap`` px between the arm and the frame's border (a video's black
    rows, a mask cropped inside) must not hide the arm: the features are those of the
    same hand touching the border, and a note says what was done."""
    hand = Hand(1.0, 0.0)
    if side == "left":  # the arm enters from the left border
        hand.mask = np.ascontiguousarray(np.rot90(hand.mask, -1))[:, :320]
    touching = hand.mask
    short = touching.copy()
    if side == "bottom":
        short[-gap:] = False
    else:
        short[:, :gap] = False
    extended, which = close_border_gap(short, 3)
    assert which == side
    np.testing.assert_array_equal(extended, touching)  # the arm's edge rows repeated
    f, ref = extract_features(short), extract_features(touching)
    check_invariants(f, short)
    assert f"the hand stopped short of the {side} border; extended to it" in f.notes
    assert f.arm is not None and f.wrist is not None and not f.wrist_from_fallback
    np.testing.assert_allclose(f.wrist, ref.wrist, atol=1.0)
    assert len(f.protrusions) == len(ref.protrusions) >= 4
    off = extract_features(short, config=FeatureConfig(border_gap=0))
    assert off.arm is None  # without it the arm is lost, as before


def test_close_border_gap_leaves_hands_that_touch_or_are_far_from_a_border() -> None:
    hand = Hand(1.0, 0.0)
    same, which = close_border_gap(hand.mask, 3)
    assert which is None and same is hand.mask  # touching the bottom already
    floating = np.zeros(SHAPE, dtype=bool)
    floating[50:120, 60:140] = True
    assert close_border_gap(floating, 3) == (floating, None)  # 50+ px from every border
    near_two = np.zeros(SHAPE, dtype=bool)
    near_two[100:237, 150:170] = True  # a strip 3 px above the bottom
    near_two[110:130, 2:150] = True  # and a narrower one 2 px from the left
    out, which = close_border_gap(near_two, 3)
    assert which == "left"  # the side whose outermost line has more hand: 20 vs 20 -> nearer
    near_two[100:237, 140:175] = True
    out, which = close_border_gap(near_two, 3)
    assert which == "bottom" and out[237:].sum() == 3 * 35
    with pytest.raises(ValueError, match="border_gap"):
        FeatureConfig(border_gap=-1)


def test_clean_mask_fills_holes_and_drops_specks_and_spikes() -> None:
    hand = Hand(1.0, 0.0)
    mask = hand.mask.copy()
    mask[disk((120, 160), 8, shape=SHAPE)] = False  # a hole in the palm
    mask[10, 10] = True  # a speck
    mask[130:133, 195:215] = True  # a spike three pixels thick is kept...
    mask[150, 195:215] = True  # ...one a pixel thick is not
    before = mask.copy()
    cleaned, blobs = clean_mask(mask, min_area=100)
    np.testing.assert_array_equal(mask, before)  # the input is not modified
    assert blobs == 2
    assert cleaned[120, 160] and not cleaned[10, 10]
    assert cleaned[131, 210] and not cleaned[150, 210]
    assert np.count_nonzero(cleaned ^ mask) < 0.02 * np.count_nonzero(mask)


def test_inputs_are_not_modified_and_results_are_read_only() -> None:
    hand = Hand(1.0, 0.0)
    mask = hand.mask.copy()
    f = extract_features(mask, previous_wrist=np.array([160.0, 160.0]))
    np.testing.assert_array_equal(mask, hand.mask)
    with pytest.raises(ValueError, match="read-only"):
        f.protrusions[0].tip[0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        f.mask[0, 0] = True


def test_other_dtypes_and_bad_arguments() -> None:
    hand = Hand(1.0, 0.0)
    f = extract_features(hand.mask.astype(np.uint8) * 255)
    assert len(f.protrusions) == 5
    with pytest.raises(ValueError, match="2-D"):
        extract_features(np.zeros((4, 4, 3), dtype=bool))
    with pytest.raises(ValueError, match="previous_wrist"):
        extract_features(hand.mask, previous_wrist=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="thresholds"):
        FeatureConfig(finger_threshold=0.9)


def test_thresholds_matter() -> None:
    """Eq. 2.1 with a threshold no width ratio reaches finds no protrusion and no wrist cut."""
    hand = Hand(1.0, 0.0)
    f = extract_features(hand.mask, config=FeatureConfig(finger_threshold=50, arm_threshold=50))
    assert f.protrusions == () and f.wrist_from_fallback
