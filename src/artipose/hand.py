"""The 23-DOF hand model of thesis fig. 2.4: a palm plate and 15 phalanges.

Frames and units
----------------
* **Camera frame** (pixels): ``x`` to the right (image column ``u``), ``y`` down (image
  row ``v``), ``z`` away from the camera. Projection is orthographic (appendix A.1):
  the image point of ``X`` is ``(X_x, X_y)``; depth ``X_z`` is not observed.
* **Hand frame**: origin at the wrist, axes ``(radial, distal, palmar)``: ``radial``
  points to the thumb side, ``distal`` from the wrist to the middle finger's MCP,
  ``palmar`` out of the palm. It is right-handed for a right hand; a left hand is the
  mirror image (its radial coordinates are negated before the palm rotation).
* **Palm orientation** ``(phi, psi, chi)`` (radians): ``R = Rz(phi) R0 R_distal(psi)
  R_radial(chi)`` maps hand to camera coordinates. ``R0`` is the initial pose of sec. 2.4
  (open palm facing the camera, fingers up); ``phi`` turns the hand in the image plane
  (positive: clockwise on the screen, since ``y`` points down), ``psi`` rotates it about
  the arm axis (pronation/supination: the wrist rotation of thesis fig. 2.26) and ``chi``
  tilts it about the radial axis (wrist flexion/extension).
* **Finger angles** (20, radians), four per finger in the order thumb, index, middle,
  ring, little. Fingers 2-5: ``(mcp_flex, mcp_abd, pip, dip)``; thumb:
  ``(cmc_flex, cmc_abd, mcp, ip)``. Flexion turns the finger toward the palmar side;
  positive abduction turns it toward the thumb side. All zeros is the open hand.

A **pose** is the vector ``(u_w, v_w, phi, psi, chi, a_1 .. a_20)`` of length 25: wrist
image position (px), palm orientation and finger angles. Batches of poses are ``(N, 25)``.

Default proportions
-------------------
Segment lengths are the ratios to hand length of Buchholz, Armstrong & Goldstein (1992),
"Anthropometric data for describing the kinematics of the human hand", *Ergonomics*
35(3):261-273, table 1 (metacarpal, proximal, middle, distal for each finger; the thumb's
three bones are its metacarpal, proximal and distal phalanx). The palm length ``P`` (wrist
to the middle MCP, the thesis' ``C_scale`` axis) is the middle metacarpal, 0.446 hand
lengths. Breadths and thickness follow the median adult values of the ANSUR survey
(Gordon et al. 1989, "1988 Anthropometric Survey of U.S. Army Personnel", NATICK/TR-89/044):
hand breadth at the metacarpals about 0.45 hand lengths, finger breadths at the proximal
joints 0.10-0.12. The palm's thickness at the metacarpals is about 0.15 hand lengths, but
its edges are rounded and thin; a flat prism of that thickness would look far too wide
edge-on, so the plate is given an effective thickness of 0.22 palm lengths (0.10 hand
lengths). The MCP and CMC positions on the palm are
rounded from the same sources and are the model's choice, not a measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "FINGERS",
    "ANGLE_NAMES",
    "FLEXION_NAMES",
    "KEYPOINT_NAMES",
    "POSE_SIZE",
    "HandShape",
    "default_hand",
    "open_pose",
    "pose_limits",
    "palm_rotation",
    "hand_points",
    "keypoints",
    "finger_segments",
    "palm_plate",
    "finger_chain",
    "finger_planes",
]

FINGERS = ("thumb", "index", "middle", "ring", "little")
ANGLE_NAMES = (
    "thumb_cmc_flex",
    "thumb_cmc_abd",
    "thumb_mcp",
    "thumb_ip",
    *(f"{f}_{j}" for f in FINGERS[1:] for j in ("mcp_flex", "mcp_abd", "pip", "dip")),
)
# each finger's three flexion angles of ANGLE_NAMES (its first, third and fourth angle):
# thumb CMC, MCP, IP; fingers 2-5 MCP, PIP, DIP
FLEXION_NAMES = tuple(tuple(ANGLE_NAMES[4 * f + a] for a in (0, 2, 3)) for f in range(5))
KEYPOINT_NAMES = (
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    *(
        f"{f}_{j}"
        for f in ("index", "middle", "ring", "pinky")
        for j in ("mcp", "pip", "dip", "tip")
    ),
)
POSE_SIZE = 25  # wrist (2) + palm orientation (3) + finger angles (20)

# Buchholz et al. (1992), segment length / hand length: metacarpal, proximal, middle, distal.
_BUCHHOLZ = {
    "thumb": (0.251, 0.196, 0.158),  # metacarpal, proximal, distal
    "index": (0.463, 0.245, 0.143, 0.097),
    "middle": (0.446, 0.266, 0.170, 0.108),
    "ring": (0.421, 0.244, 0.165, 0.107),
    "little": (0.414, 0.204, 0.117, 0.093),
}
_PALM_PER_HAND = _BUCHHOLZ["middle"][0]


def _default_lengths() -> NDArray[np.float64]:
    """(5, 3) phalanx lengths in palm lengths (thumb: metacarpal, proximal, distal)."""
    rows = [_BUCHHOLZ["thumb"]] + [_BUCHHOLZ[f][1:] for f in FINGERS[1:]]
    return np.asarray(rows, dtype=float) / _PALM_PER_HAND


# Capsule radii in palm lengths (half the ANSUR breadths / 0.446), tapering distally.
_RADII = np.array(
    [
        [0.150, 0.125, 0.110],  # thumb
        [0.115, 0.100, 0.088],
        [0.120, 0.104, 0.090],
        [0.112, 0.098, 0.085],
        [0.100, 0.088, 0.078],
    ]
)
# Joint bases on the palm, hand-frame (radial, distal) in palm lengths: thumb CMC and MCPs.
_BASES = np.array([[0.20, 0.18], [0.26, 0.95], [0.0, 1.00], [-0.22, 0.96], [-0.42, 0.86]])
# In-plane direction of each finger at rest, degrees from distal toward radial.
_SPLAY = np.array([50.0, 6.0, 0.0, -6.0, -14.0])
# Thumb: its metacarpal leaves the palm plane toward the palmar side and is rolled about
# its own axis, so that its flexion sweeps across the palm (opposition).
_THUMB_LIFT = np.deg2rad(25.0)
_THUMB_ROLL = np.deg2rad(-55.0)
# Palm plate outline (convex), hand-frame (radial, distal) in palm lengths.
_PALM_OUTLINE = np.array(
    [
        [-0.27, 0.0],
        [0.25, 0.0],
        [0.38, 0.30],
        [0.42, 0.80],
        [0.36, 0.97],
        [0.0, 1.04],
        [-0.24, 1.00],
        [-0.50, 0.89],
        [-0.48, 0.45],
    ]
)
_PALM_HALF_THICKNESS = 0.11  # palm lengths: an effective plate (see the module docstring)

# Joint limits (degrees) per finger: flex1, abd, flex2, flex3 (thumb: cmc flex, cmc abd, mcp, ip).
_FINGER_LIMITS = np.array(
    [
        [[-15.0, 60.0], [-20.0, 45.0], [-10.0, 70.0], [-15.0, 85.0]],
        *([[[-20.0, 95.0], [-25.0, 25.0], [0.0, 110.0], [0.0, 90.0]]] * 4),
    ]
)


def _rot(a: NDArray[np.float64], i: int, j: int) -> NDArray[np.float64]:
    """(..., 3, 3) rotations by angles ``a`` (...) in the plane of axes ``i`` -> ``j``: the
    identity with ``[[c, -s], [s, c]]`` in rows and columns ``(i, j)``."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 3 - i - j, 3 - i - j] = 1.0
    out[..., i, i], out[..., i, j] = c, -s
    out[..., j, i], out[..., j, j] = s, c
    return out


def _rot_x(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return _rot(a, 1, 2)


def _rot_y(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return _rot(a, 2, 0)


def _rot_z(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return _rot(a, 0, 1)


def _finger_bases() -> NDArray[np.float64]:
    """(5, 3, 3) rotations from each finger's frame ``(lat, long, flex)`` to the hand frame.

    ``long`` is the finger's direction at rest, ``flex`` the direction it flexes toward
    (palmar for fingers 2-5) and ``lat = long x flex`` its flexion axis.
    """
    bases = np.empty((5, 3, 3))
    for i, splay in enumerate(np.deg2rad(_SPLAY)):
        # At zero splay the finger frame is the hand frame (lat = radial, long = distal,
        # flex = palmar); R_z(-s) turns long toward radial by s.
        base = _rot_z(np.asarray(-splay))
        if i == 0:
            base = base @ _rot_x(np.asarray(_THUMB_LIFT)) @ _rot_y(np.asarray(_THUMB_ROLL))
        bases[i] = base
    return bases


@dataclass(frozen=True)
class HandShape:
    """A hand's shape, in pixels.

    ``palm_length`` is the wrist-to-middle-MCP distance (the thesis' ``C_scale`` once the
    hand is seen in the image). ``lengths`` (5, 3) and ``radii`` (5, 3) are the phalanges'
    lengths and capsule radii (px); ``bases`` (5, 2) the thumb CMC and the four MCPs in
    hand-frame ``(radial, distal)`` px; ``palm_outline`` (K, 2) the convex palm plate in the
    same coordinates; ``palm_half_thickness`` (px). ``side`` is ``'right'`` or ``'left'``.
    """

    palm_length: float
    lengths: NDArray[np.float64]
    radii: NDArray[np.float64]
    bases: NDArray[np.float64]
    palm_outline: NDArray[np.float64]
    palm_half_thickness: float
    side: Literal["right", "left"] = "right"
    finger_frames: NDArray[np.float64] = field(default_factory=_finger_bases, repr=False)

    def __post_init__(self) -> None:
        # own float copies (a mirrored or scaled hand shares no array with this one),
        # checked once here so that every user of a shape can rely on them
        if self.side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', not {self.side!r}")
        for name in ("palm_length", "palm_half_thickness"):
            v = getattr(self, name)
            arr = np.asarray(v)
            if arr.ndim or arr.dtype.kind not in "iuf" or not (math.isfinite(arr) and arr > 0):
                raise ValueError(f"{name} must be a finite number > 0 px, got {v!r}")
            object.__setattr__(self, name, float(arr))
        for name, want, positive in (
            ("lengths", (5, 3), True),
            ("radii", (5, 3), True),
            ("bases", (5, 2), False),
            ("palm_outline", (-1, 2), False),
            ("finger_frames", (5, 3, 3), False),
        ):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.ndim != len(want) or any(
                w not in (-1, a) for w, a in zip(want, arr.shape, strict=True)
            ):
                shown = "(K, 2)" if name == "palm_outline" else str(want)
                raise ValueError(f"{name} must have shape {shown}, got {arr.shape}")
            if not np.isfinite(arr).all() or (positive and (arr <= 0).any()):
                raise ValueError(f"{name} must be finite{' and > 0 px' if positive else ''}")
            object.__setattr__(self, name, arr)
        if len(self.palm_outline) < 3:
            raise ValueError(f"palm_outline needs at least 3 points, got {len(self.palm_outline)}")

    def scaled(self, factor: float) -> HandShape:
        """The same hand ``factor`` times larger (``factor`` > 0)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"factor must be a finite number > 0, got {factor!r}")
        return replace(
            self,
            palm_length=self.palm_length * factor,
            lengths=self.lengths * factor,
            radii=self.radii * factor,
            bases=self.bases * factor,
            palm_outline=self.palm_outline * factor,
            palm_half_thickness=self.palm_half_thickness * factor,
        )

    def with_phalanges(
        self, length_factors: ArrayLike = 1.0, radius_factors: ArrayLike = 1.0
    ) -> HandShape:
        """Phalanx lengths and radii multiplied by factors (> 0) broadcast to (5, 3)."""
        factors = {}
        for name, f in (("length_factors", length_factors), ("radius_factors", radius_factors)):
            arr = np.asarray(f, float)
            try:
                factors[name] = np.broadcast_to(arr, (5, 3))
            except ValueError:
                raise ValueError(
                    f"{name} must broadcast to (5, 3), got shape {arr.shape}"
                ) from None
            if not (np.isfinite(arr).all() and (arr > 0).all()):
                raise ValueError(f"{name} must be finite and > 0")
        return replace(
            self,
            lengths=self.lengths * factors["length_factors"],
            radii=self.radii * factors["radius_factors"],
        )

    def mirrored(self) -> HandShape:
        """The other hand (left for right and back)."""
        return replace(self, side="left" if self.side == "right" else "right")

    @property
    def finger_lengths(self) -> NDArray[np.float64]:
        """(5,) total length of each finger's three phalanges (px)."""
        return self.lengths.sum(axis=1)


def default_hand(palm_length: float = 100.0, side: Literal["right", "left"] = "right") -> HandShape:
    """The anthropometric default hand with the given palm length (px, > 0; checked with
    ``side`` by :class:`HandShape`)."""
    p = float(palm_length)
    return HandShape(
        palm_length=p,
        lengths=_default_lengths() * p,
        radii=_RADII * p,
        bases=_BASES * p,
        palm_outline=_PALM_OUTLINE * p,
        palm_half_thickness=_PALM_HALF_THICKNESS * p,
        side=side,
    )


def open_pose(wrist: ArrayLike = (160.0, 200.0), phi: float = 0.0) -> NDArray[np.float64]:
    """(25,) the initial pose of sec. 2.4: open palm facing the camera, fingers stretched
    and spread, wrist at image point ``wrist`` and turned ``phi`` in the image plane."""
    pose = np.zeros(POSE_SIZE)
    pose[:2] = wrist
    pose[2] = phi
    pose[5:] = np.deg2rad(np.tile([0.0, 0.0, 0.0, 0.0], 5))
    pose[5 + 1] = np.deg2rad(10.0)  # thumb spread a little away from the index
    return pose


def pose_limits() -> NDArray[np.float64]:
    """(25, 2) lower and upper limit of each pose parameter (px and radians).

    The wrist and ``phi`` are unbounded; ``psi`` is limited to the forearm's rotation range
    (±100°), ``chi`` to the wrist's flexion (±80°); finger limits are the active ranges of
    motion of the usual clinical tables, rounded.
    """
    lim = np.empty((POSE_SIZE, 2))
    lim[:3] = [-np.inf, np.inf]
    lim[3] = np.deg2rad([-100.0, 100.0])
    lim[4] = np.deg2rad([-80.0, 80.0])
    lim[5:] = np.deg2rad(_FINGER_LIMITS.reshape(20, 2))
    return lim


_R0 = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def palm_rotation(orientation: ArrayLike) -> NDArray[np.float64]:
    """(..., 3, 3) hand-to-camera rotation for orientations ``(..., 3) = (phi, psi, chi)``."""
    o = np.asarray(orientation, dtype=float)
    return _rot_z(o[..., 0]) @ _R0 @ _rot_y(o[..., 1]) @ _rot_x(o[..., 2])


def _chains(shape: HandShape, angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 5, 4, 3) joint positions of each finger (base, two joints, tip) in the hand frame."""
    a = angles.reshape(-1, 5, 4)
    flex1, abd, flex2, flex3 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    base = shape.finger_frames[None] @ _rot_z(-abd)  # (N, 5, 3, 3)
    r1 = base @ _rot_x(flex1)
    r2 = r1 @ _rot_x(flex2)
    r3 = r2 @ _rot_x(flex3)
    dirs = np.stack([r1[..., :, 1], r2[..., :, 1], r3[..., :, 1]], axis=2)  # (N, 5, 3, 3)
    steps = dirs * shape.lengths[None, :, :, None]
    origin = np.zeros((a.shape[0], 5, 1, 3))
    origin[..., 0, :2] = shape.bases
    return np.concatenate([origin, origin + np.cumsum(steps, axis=2)], axis=2)


def _to_camera(
    shape: HandShape, poses: NDArray[np.float64], local: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Hand-frame points ``(N, ..., 3)`` to camera coordinates for poses (N, 25)."""
    if shape.side == "left":
        local = local * np.array([-1.0, 1.0, 1.0])
    rot = palm_rotation(poses[:, 2:5])  # (N, 3, 3)
    flat = local.reshape(local.shape[0], -1, 3)
    out = np.einsum("nij,nkj->nki", rot, flat)
    out[..., :2] += poses[:, None, :2]
    return out.reshape(local.shape)


def _as_batch(poses: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    p = np.asarray(poses, dtype=float)
    single = p.ndim == 1
    p = np.atleast_2d(p)
    if p.ndim != 2 or p.shape[-1] != POSE_SIZE:
        raise ValueError(
            f"poses must be ({POSE_SIZE},) or (N, {POSE_SIZE}), got shape {np.shape(poses)}"
        )
    return p, single


def hand_points(shape: HandShape, poses: ArrayLike) -> NDArray[np.float64]:
    """(N, 5, 4, 3) camera-frame joint positions of every finger (base, joint, joint, tip)
    for poses (N, 25) (or (5, 4, 3) for one pose of shape (25,))."""
    p, single = _as_batch(poses)
    if p.shape[0] == 0:
        return np.zeros((0, 5, 4, 3))
    pts = _to_camera(shape, p, _chains(shape, p[:, 5:]))
    return pts[0] if single else pts


def keypoints(shape: HandShape, poses: ArrayLike) -> NDArray[np.float64]:
    """(N, 21, 3) camera-frame keypoints in MediaPipe's order (wrist, thumb CMC/MCP/IP/tip,
    index MCP/PIP/DIP/tip, ..., pinky tip); ``[..., :2]`` are the image points (u, v)."""
    p, single = _as_batch(poses)
    fingers = hand_points(shape, p).reshape(p.shape[0], 20, 3)
    wrist = np.zeros((p.shape[0], 1, 3))
    wrist[:, 0, :2] = p[:, :2]
    kp = np.concatenate([wrist, fingers], axis=1)
    return kp[0] if single else kp


def finger_segments(
    shape: HandShape, poses: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Capsules of the 15 phalanges: start (N, 15, 3), end (N, 15, 3), radius (15,) px.

    Order: thumb metacarpal, proximal, distal, index proximal, middle, distal, ... .
    """
    p, _ = _as_batch(poses)
    pts = hand_points(shape, p)
    return (
        pts[:, :, :3].reshape(p.shape[0], 15, 3),
        pts[:, :, 1:].reshape(p.shape[0], 15, 3),
        shape.radii.reshape(15),
    )


def palm_plate(shape: HandShape, poses: ArrayLike) -> NDArray[np.float64]:
    """(N, 2, K, 3) camera-frame vertices of the palm plate's two faces (palmar, dorsal)."""
    p, _ = _as_batch(poses)
    k = len(shape.palm_outline)
    if p.shape[0] == 0:
        return np.zeros((0, 2, k, 3))
    local = np.zeros((p.shape[0], 2, k, 3))
    local[:, :, :, :2] = shape.palm_outline
    local[:, 0, :, 2] = shape.palm_half_thickness
    local[:, 1, :, 2] = -shape.palm_half_thickness
    return _to_camera(shape, p, local)


def finger_chain(
    shape: HandShape,
    rotations: NDArray[np.float64],
    wrists: NDArray[np.float64],
    finger: int,
    angles: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(G, 4, 3) camera-frame base, joints and tip of one ``finger`` for G candidates.

    ``rotations`` (G, 3, 3) palm rotations (:func:`palm_rotation`), ``wrists`` (G, 2) image
    wrist points, ``angles`` (G, 4) that finger's four angles. The same numbers as
    :func:`hand_points`, for one finger only (the search scores fingers one at a time).
    """
    a = np.asarray(angles, float)
    base = shape.finger_frames[finger][None] @ _rot_z(-a[:, 1])
    r1 = base @ _rot_x(a[:, 0])
    r2 = r1 @ _rot_x(a[:, 2])
    r3 = r2 @ _rot_x(a[:, 3])
    steps = (
        np.stack([r1[:, :, 1], r2[:, :, 1], r3[:, :, 1]], axis=1)
        * shape.lengths[finger][None, :, None]
    )
    local = np.zeros((len(a), 4, 3))
    local[:, 0, :2] = shape.bases[finger]
    local[:, 1:] = local[:, :1] + np.cumsum(steps, axis=1)
    if shape.side == "left":
        local = local * np.array([-1.0, 1.0, 1.0])
    out = np.einsum("gij,gkj->gki", rotations, local)
    out[..., :2] += wrists[:, None, :]
    return out


def finger_planes(shape: HandShape, poses: ArrayLike) -> NDArray[np.float64]:
    """(N, 5, 3, 3) camera-frame rotation of each finger's flexion plane (thesis eq. 4.6).

    Column 0 is the direction of the finger's first bone at zero flexion, column 1 the
    direction it flexes toward (palmar; the thumb's is rolled, see the module notes) and
    column 2 their cross product. A finger is then the planar chain of
    :mod:`artipose.chain`: joint ``i`` lies at ``base + Σ_{j<=i} r_j (cos θ*_j c_0 +
    sin θ*_j c_1)`` with ``θ*`` the cumulative flexion angles ``(flex1, flex2, flex3)``
    (``(cmc_flex, mcp, ip)`` for the thumb); the abduction turns the plane. For one pose
    (25,) the result is (5, 3, 3).
    """
    p, single = _as_batch(poses)
    abd = p[:, 5:].reshape(-1, 5, 4)[..., 1]
    frame = shape.finger_frames[None] @ _rot_z(-abd)  # (N, 5, 3, 3) finger -> hand
    a, b = frame[..., :, 1], frame[..., :, 2]
    if shape.side == "left":
        a = a * np.array([-1.0, 1.0, 1.0])
        b = b * np.array([-1.0, 1.0, 1.0])
    rot = palm_rotation(p[:, 2:5])[:, None]  # (N, 1, 3, 3)
    a = np.einsum("nfij,nfj->nfi", np.broadcast_to(rot, frame.shape), a)
    b = np.einsum("nfij,nfj->nfi", np.broadcast_to(rot, frame.shape), b)
    out = np.stack([a, b, np.cross(a, b)], axis=-1)
    return out[0] if single else out
