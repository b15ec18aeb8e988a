"""Skeletons of the human hand and body as planar chains, and their default constraints.

A skeleton names its keypoints in the order a detector writes them (its *layouts*) and cuts
them into chains that :mod:`artipose.lift` can bound one at a time. A chain is a sequence
of keypoints ``root -> ... -> end`` whose bones stay in one plane as the joints move:

* **hand** (21 points, MediaPipe's order, also COCO-WholeBody's hands): each finger from
  its base joint, ``MCP -> PIP -> DIP -> tip`` (proximal, middle, distal phalanx; the
  PIP and DIP hinge about parallel axes, so the three bones share a plane), the thumb
  ``CMC -> MCP -> IP -> tip`` (metacarpal, proximal, distal phalanx), and the five palm
  rays ``wrist -> base`` as single bones.
* **body** (MediaPipe pose 33, COCO 17, Halpe 26, or OpenPose's BODY_25, COCO 18 and MPI
  15 points): each arm ``shoulder -> elbow -> wrist``
  and each leg ``hip -> knee -> ankle`` (two bones are always in one plane), and the
  torso's shoulder-shoulder, hip-hip and shoulder-hip bones as single bones.

Each chain takes its rules from one table of a constraints file (``hand.toml`` or
``body.toml``, packaged with artipose; ``--constraints FILE`` for an edited copy). A
table holds ``rules = [...]`` in the syntax of :mod:`artipose.constraints`, over the
names ``theta1..theta_n, r1..r_n`` of its chain (``theta_i`` the flexion at joint ``i``
from the chain's root, ``r_i`` the length of bone ``i``).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType

from .constraints import parse_rules
from .hand import KEYPOINT_NAMES as HAND_KEYPOINTS
from .modelfile import InputError

__all__ = [
    "Chain",
    "Skeleton",
    "SKELETONS",
    "FINGER_TABLES",
    "get_skeleton",
    "load_constraints",
    "constraints_source",
    "finger_rules",
]

#: The fingers of the hand constraints file, in its order: ``[finger.<name>]``.
FINGER_TABLES = ("thumb", "index", "middle", "ring", "little")

MEDIAPIPE_POSE = (
    "nose",
    "left_eye_inner",
    "left_eye",
    "left_eye_outer",
    "right_eye_inner",
    "right_eye",
    "right_eye_outer",
    "left_ear",
    "right_ear",
    "mouth_left",
    "mouth_right",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_pinky",
    "right_pinky",
    "left_index",
    "right_index",
    "left_thumb",
    "right_thumb",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_heel",
    "right_heel",
    "left_foot_index",
    "right_foot_index",
)
COCO_BODY = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)

# OpenPose's body layouts (its output documentation, POSE_BODY_PART_MAPPING): BODY_25,
# the default, and the older COCO (18 points) and MPI (15 points) models
OPENPOSE_BODY25 = (
    "nose",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "mid_hip",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_eye",
    "left_eye",
    "right_ear",
    "left_ear",
    "left_big_toe",
    "left_small_toe",
    "left_heel",
    "right_big_toe",
    "right_small_toe",
    "right_heel",
)
# points 1-13 of OpenPose's COCO and MPI models: the neck, the arms and the legs
_OPENPOSE_NECK_TO_ANKLES = (
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
)
OPENPOSE_COCO18 = (
    ("nose",) + _OPENPOSE_NECK_TO_ANKLES + ("right_eye", "left_eye", "right_ear", "left_ear")
)
OPENPOSE_MPI15 = ("head_top",) + _OPENPOSE_NECK_TO_ANKLES + ("chest",)
# Halpe's 26 points (AlphaPose, MMPose's body8-halpe26 models): COCO's 17, then head,
# neck, hip and the feet
HALPE26 = COCO_BODY + (
    "head",
    "neck",
    "hip",
    "left_big_toe",
    "right_big_toe",
    "left_small_toe",
    "right_small_toe",
    "left_heel",
    "right_heel",
)


@dataclass(frozen=True)
class Chain:
    """A planar chain of a skeleton.

    Attributes
    ----------
    name : str
        ``"index"``, ``"left_arm"``, ``"palm_thumb"``, ...
    joints : tuple of str
        Keypoint names from the root to the end; bone ``i`` (1-based) joins
        ``joints[i-1]`` to ``joints[i]``.
    table : str
        The constraints table of its rules (``"finger.index"``, ``"arm"``, ``"palm"``).
    """

    name: str
    joints: tuple[str, ...]
    table: str

    @property
    def links(self) -> int:
        """Number of bones ``n = len(joints) - 1``."""
        return len(self.joints) - 1

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The names its rules may use: ``theta1..theta_n, r1..r_n``."""
        n = self.links
        return tuple(f"theta{i}" for i in range(1, n + 1)) + tuple(f"r{i}" for i in range(1, n + 1))


@dataclass(frozen=True)
class Skeleton:
    """Keypoint layouts, the chains cut from them and the default constraints file.

    Attributes
    ----------
    name : str
    layouts : mapping of str to tuple of str
        Layout name (``"mediapipe_pose"``, ``"coco"``, ``"hand21"``) to the keypoint
        names in the order a detector writes them.
    chains : tuple of Chain
    constraints_file : str
        File name of the packaged default constraints (in ``artipose/data``).
    """

    name: str
    layouts: Mapping[str, tuple[str, ...]]
    chains: tuple[Chain, ...]
    constraints_file: str

    def layout_for(self, count: int) -> str:
        """The layout with ``count`` keypoints; ValueError (one line) if there is none."""
        for layout, names in self.layouts.items():
            if len(names) == count:
                return layout
        need = " or ".join(f"{len(v)} ({k})" for k, v in self.layouts.items())
        raise ValueError(
            f"{count} landmarks per frame found; the {self.name} skeleton needs {need}"
        )

    def indices(self, layout: str, chain: Chain) -> tuple[int, ...]:
        """Positions of the chain's joints in the keypoints of ``layout``."""
        names = self.layouts[layout]
        return tuple(names.index(j) for j in chain.joints)

    @property
    def tables(self) -> tuple[str, ...]:
        """The constraints tables its chains use, in order of first use."""
        return tuple(dict.fromkeys(c.table for c in self.chains))


def _hand() -> Skeleton:
    fingers = [Chain("thumb", ("thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip"), "finger.thumb")]
    for table, prefix in zip(FINGER_TABLES[1:], ("index", "middle", "ring", "pinky"), strict=True):
        joints = tuple(f"{prefix}_{j}" for j in ("mcp", "pip", "dip", "tip"))
        fingers.append(Chain(table, joints, f"finger.{table}"))
    bases = ("thumb_cmc", "index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp")
    palm = [
        Chain(f"palm_{f}", ("wrist", base), "palm")
        for f, base in zip(FINGER_TABLES, bases, strict=True)
    ]
    return Skeleton(
        "hand",
        MappingProxyType({"hand21": tuple(HAND_KEYPOINTS)}),
        tuple(fingers + palm),
        "hand.toml",
    )


def _body() -> Skeleton:
    chains = []
    for side in ("left", "right"):
        chains.append(
            Chain(f"{side}_arm", (f"{side}_shoulder", f"{side}_elbow", f"{side}_wrist"), "arm")
        )
    for side in ("left", "right"):
        chains.append(Chain(f"{side}_leg", (f"{side}_hip", f"{side}_knee", f"{side}_ankle"), "leg"))
    chains += [
        Chain("shoulders", ("left_shoulder", "right_shoulder"), "torso"),
        Chain("hips", ("left_hip", "right_hip"), "torso"),
        Chain("left_side", ("left_shoulder", "left_hip"), "torso"),
        Chain("right_side", ("right_shoulder", "right_hip"), "torso"),
    ]
    return Skeleton(
        "body",
        MappingProxyType(
            {
                "mediapipe_pose": MEDIAPIPE_POSE,
                "coco": COCO_BODY,
                "halpe26": HALPE26,
                "openpose_body25": OPENPOSE_BODY25,
                "openpose_coco18": OPENPOSE_COCO18,
                "openpose_mpi15": OPENPOSE_MPI15,
            }
        ),
        tuple(chains),
        "body.toml",
    )


#: The known skeletons by name.
SKELETONS: Mapping[str, Skeleton] = MappingProxyType({"hand": _hand(), "body": _body()})


def get_skeleton(name: str) -> Skeleton:
    """The skeleton called ``name``; ValueError listing the known ones otherwise."""
    try:
        return SKELETONS[name]
    except KeyError:
        raise ValueError(f"unknown skeleton {name!r}; known: {', '.join(SKELETONS)}") from None


def _read_toml(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: not valid TOML ({' '.join(str(err).split())})") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from None


def _table(doc: dict, key: str, path: str) -> list[str]:
    node: object = doc
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise InputError(f"{path}: missing table [{key}]")
        node = node[part]
    if not isinstance(node, dict):
        raise InputError(f"{path}: [{key}] is not a table")
    rules = node.get("rules")
    if not isinstance(rules, list) or not all(isinstance(r, str) for r in rules):
        raise InputError(f"{path}: [{key}] needs 'rules', a list of strings")
    return list(rules)


def _default_path(skeleton: Skeleton) -> str:
    return os.fspath(resources.files("artipose") / "data" / skeleton.constraints_file)


def constraints_source(skeleton: Skeleton, path: str | os.PathLike[str] | None = None) -> str:
    """Where a lifting's rules came from, for its outputs: ``path``, or ``'packaged
    hand.toml'`` (the skeleton's packaged file) without one."""
    return os.fspath(path) if path else f"packaged {skeleton.constraints_file}"


def load_constraints(
    skeleton: str | Skeleton, path: str | os.PathLike[str] | None = None
) -> dict[str, list[str]]:
    """The rules of every table the skeleton's chains use: ``{table: [rule, ...]}``.

    ``path`` is a constraints file (default: the packaged ``hand.toml`` or ``body.toml``).
    Every rule is parsed against the names of each chain that uses its table, so a file
    that loads is a file that lifts. Raises :class:`~artipose.modelfile.InputError`
    (one line, ``PATH: what is wrong``) for a missing or malformed file, a missing table or
    a rule that does not parse.
    """
    sk = get_skeleton(skeleton) if isinstance(skeleton, str) else skeleton
    return _load_tables(sk, sk.tables, path)


def _load_tables(
    sk: Skeleton, keys: tuple[str, ...], path: str | os.PathLike[str] | None
) -> dict[str, list[str]]:
    where = _default_path(sk) if path is None else os.fspath(path)
    doc = _read_toml(where)
    out: dict[str, list[str]] = {}
    for key in keys:
        rules = _table(doc, key, where)
        for chain in (c for c in sk.chains if c.table == key):
            try:
                parse_rules(rules, chain.parameter_names)
            except ValueError as err:
                raise InputError(f"{where}: [{key}] {err}") from None
        out[key] = rules
    return out


def finger_rules(path: str | os.PathLike[str] | None = None) -> dict[str, list[str]]:
    """The rules of each finger of a hand constraints file: ``{finger: [rule, ...]}``.

    Keys are :data:`FINGER_TABLES` (``thumb, index, middle, ring, little``), from the tables
    ``[finger.<name>]``; each rule is over ``theta1, theta2, theta3, r1, r2, r3`` of the
    finger's chain from its base joint (thumb CMC -> MCP -> IP -> tip with ``r1`` the
    metacarpal; fingers MCP -> PIP -> DIP -> tip), flexion positive toward the palm, in
    rad. ``path`` defaults to the packaged ``hand.toml``. Raises
    :class:`~artipose.modelfile.InputError` like :func:`load_constraints`.
    """
    tables = _load_tables(SKELETONS["hand"], tuple(f"finger.{f}" for f in FINGER_TABLES), path)
    return {f: tables[f"finger.{f}"] for f in FINGER_TABLES}
