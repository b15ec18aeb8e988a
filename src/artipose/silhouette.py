"""Protrusion features and the wrist from a binary hand silhouette (thesis sec. 2.3).

The silhouette is thinned to its skeleton, the skeleton is split into branches
from end points to branch points, and each branch is walked from its end point
while the silhouette's width ``w(i)`` perpendicular to the skeleton is measured
(direction from the points ``i - k`` and ``i + k``, eq. 2.2).  The branch is cut
at the first point where the width exceeds ``threshold`` times the mean width
so far (eq. 2.1)::

    (i - 1) * w(i) / sum_{j < i} w(j) > threshold

The piece from the end point to the cut is a *protrusion* (a finger candidate):
its tip-side end point, its palm-side end point (the cut) and its central axis.
A branch whose end point lies on the image border is the *arm*; it is cut with
a lower threshold and its cut point is the *wrist*.  When the arm gives no cut,
the wrist is the skeleton point nearest the previous frame's wrist (fig. 2.9).

Conventions
-----------
* Masks are ``bool`` arrays of shape ``(H, W)``, ``True`` = hand.
* Image points are ``(u, v) = (column, row)`` in float pixels; pixel centres
  lie at integer coordinates, so pixel ``mask[v, u]`` is the point ``(u, v)``.
* Lengths and widths are in pixels (px).
* The hand is wholly inside the frame except for the arm, which enters from an
  image border (usually the bottom one).

Choices not fixed by the thesis (each documented where it is made):

* The skeleton (Zhang-Suen thinning) is computed on the mask extended past the
  image border by edge replication, so that the arm's skeleton runs into the
  border instead of forking half an arm width short of it.
* Spurs are pruned by how far they stick out of the maximal disc at their
  branch point, not by their own length (a one-pixel bump on the palm grows a
  spur as long as the palm's radius).
* The walk of eq. 2.1 starts past the fingertip's rounded cap and past chords
  cut off by the image border; the mean width is taken from there.
* The fingertip is the finger's axis (a line fitted to its skeleton) followed
  out to the silhouette boundary: the skeleton stops about one finger radius
  short of the tip, often bent toward a corner of it.
* A cut piece counts as a protrusion only if it is longer than
  ``min_branch_fraction * sqrt(area)`` and than ``min_aspect`` times its width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from skimage.measure import label
from skimage.morphology import skeletonize

__all__ = [
    "FeatureConfig",
    "Protrusion",
    "Features",
    "SilhouetteError",
    "FILLS_FRAME",
    "clean_mask",
    "close_border_gap",
    "extract_features",
]

# 8-neighbourhood offsets (row, column)
_OFFSETS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])
_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class FeatureConfig:
    """Thresholds of the feature extraction (thesis sec. 2.3).

    Attributes
    ----------
    finger_threshold : float
        Eq. 2.1 threshold for finger branches: cut where the width exceeds this
        multiple of the mean width so far.  A finger entering the palm widens
        2-5 fold at once; width noise along a finger stays under ~1.4 even for
        8 px fingers with ±1 px boundary jitter.
    arm_threshold : float
        Eq. 2.1 threshold for the arm branch (lower, so that the wrist is cut;
        thesis sec. 2.3).  The palm is ~1.4-1.6 times as wide as the wrist.
    width_step : int
        ``k`` of eq. 2.2: the skeleton direction at point ``i`` is that of the
        chord from point ``i - k`` to point ``i + k``.
    min_branch_fraction : float
        A skeleton spur is pruned when it sticks out of the maximal disc at its
        branch point by less than ``min_branch_fraction * sqrt(area)`` px; a
        protrusion must be at least that long too.
    min_area : int
        A cleaned silhouette with fewer pixels is "no hand".
    min_points : int
        No cut is accepted before this many skeleton points (the mean width of
        eq. 2.1 is meaningless over one or two points).
    min_aspect : float
        A protrusion must be longer than ``min_aspect`` times its width (90th
        percentile along it); this rejects the stubs and wedges cut from
        skeleton ends in the palm's corners.
    border_margin : float
        A branch end within this many px of the image border touches it.
    border_gap : int
        A hand that touches no image border but stops at most this many px short of one
        (a dark edge of a video frame, a mask cropped a pixel inside) is extended to that
        border by repeating its outermost row or column there (the side whose outermost
        line holds the most hand pixels, where several are that near): the arm enters
        from a border (sec. 2.3). 0 turns it off.
    max_fill : float
        A mask covering more than this fraction of the image is not a hand.
    """

    finger_threshold: float = 1.8
    arm_threshold: float = 1.25
    width_step: int = 3
    min_branch_fraction: float = 0.1
    min_area: int = 200
    min_points: int = 4
    min_aspect: float = 0.8
    border_margin: float = 2.0
    border_gap: int = 3
    max_fill: float = 0.9

    def __post_init__(self) -> None:
        if not self.finger_threshold > 1.0 or not self.arm_threshold > 1.0:
            raise ValueError(
                "thresholds of eq. 2.1 must exceed 1, got "
                f"finger_threshold={self.finger_threshold}, arm_threshold={self.arm_threshold}"
            )
        if self.width_step < 1:
            raise ValueError(f"width_step must be >= 1, got {self.width_step}")
        if self.min_branch_fraction < 0 or self.min_area < 1 or self.min_points < 1:
            raise ValueError(
                "expected min_branch_fraction >= 0, min_area >= 1, min_points >= 1, got "
                f"{self.min_branch_fraction}, {self.min_area}, {self.min_points}"
            )
        if not 0.0 < self.max_fill <= 1.0:
            raise ValueError(f"max_fill must be in (0, 1], got {self.max_fill}")
        if self.border_gap < 0:
            raise ValueError(f"border_gap must be >= 0, got {self.border_gap}")


@dataclass(frozen=True)
class Protrusion:
    """A protrusion feature: a piece of a skeleton branch from its end to its cut.

    Attributes
    ----------
    tip : (2,) ndarray of float64
        Tip-side end point ``(u, v)``, px.  For a finger it is the skeleton end
        extended along the axis to the silhouette boundary (the fingertip); for
        the arm and for branches truncated by the frame it lies on the border.
    base : (2,) ndarray of float64
        Palm-side end point = cut point ``(u, v)``, px (the wrist for the arm).
    axis : (K, 2) ndarray of float64
        Central axis polyline from ``tip`` to ``base``, ``(u, v)`` px: the tip,
        then the skeleton pixels from about one finger radius below the
        skeleton end (the end itself bends in the fingertip) to the cut.
    width : (K,) ndarray of float64
        Silhouette width perpendicular to the axis at each axis point, px.
    length : float
        Arc length of ``axis``, px.
    """

    tip: NDArray[np.float64]
    base: NDArray[np.float64]
    axis: NDArray[np.float64]
    width: NDArray[np.float64]
    length: float


@dataclass(frozen=True)
class Features:
    """Everything sec. 2.3 extracts from one silhouette.

    Attributes
    ----------
    protrusions : tuple of Protrusion
        Finger candidates (the arm excluded), in no particular order.
    wrist : (2,) ndarray of float64 or None
        Wrist point ``(u, v)`` px, or None when neither a cut nor a fallback
        gave one.
    wrist_from_fallback : bool
        True when the wrist does not come from a cut of the arm branch (fig. 2.9).
    arm : Protrusion or None
        The arm branch from its border end (``tip``) to the arm point nearest
        the wrist (``base``; equal to ``wrist`` unless the fallback picked a
        skeleton point off the arm branch).
    arm_direction : (2,) ndarray of float64 or None
        Unit vector from the wrist toward the arm's border end.
    skeleton_bits, mask_bits : ndarray of uint8
        The pruned skeleton and the cleaned silhouette actually used (see
        :func:`clean_mask`), bit-packed (a tracker keeps every frame's features: a
        720p frame's two masks take 1.8 MB unpacked); read them as :attr:`skeleton`
        and :attr:`mask`.
    image_shape : (H, W)
    blobs : int
        Number of 8-connected components in the input mask.
    notes : tuple of str
        Human-readable warnings, one line each.
    """

    protrusions: tuple[Protrusion, ...]
    wrist: NDArray[np.float64] | None
    wrist_from_fallback: bool
    arm: Protrusion | None
    arm_direction: NDArray[np.float64] | None
    skeleton_bits: NDArray[np.uint8]
    mask_bits: NDArray[np.uint8]
    image_shape: tuple[int, int]
    blobs: int
    notes: tuple[str, ...]

    @property
    def skeleton(self) -> NDArray[np.bool_]:
        """(H, W) bool: the pruned skeleton."""
        return _unpack(self.skeleton_bits, self.image_shape)

    @property
    def mask(self) -> NDArray[np.bool_]:
        """(H, W) bool: the cleaned silhouette actually used."""
        return _unpack(self.mask_bits, self.image_shape)


def _unpack(bits: NDArray[np.uint8], shape: tuple[int, int]) -> NDArray[np.bool_]:
    out = np.unpackbits(bits, count=shape[0] * shape[1]).reshape(shape).astype(bool)
    out.flags.writeable = False
    return out


FILLS_FRAME = "the silhouette fills the frame"
"""The start of the :class:`SilhouetteError` of a mask over ``FeatureConfig.max_fill``."""


class SilhouetteError(ValueError):
    """No usable hand in the mask; ``str(err)`` is one line saying why."""


def _check_mask(mask: ArrayLike) -> NDArray[np.bool_]:
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"expected a 2-D mask of shape (H, W), got shape {mask.shape}")
    if mask.dtype != np.bool_:
        if not np.issubdtype(mask.dtype, np.number):
            raise ValueError(f"expected a bool mask, got dtype {mask.dtype}")
        mask = mask != 0
    return mask


def _bbox(mask: NDArray[np.bool_], pad: int) -> tuple[slice, slice]:
    """Bounding box of ``mask``'s True pixels grown by ``pad`` px, clipped to the image."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (
        slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, h)),
        slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, w)),
    )


def clean_mask(mask: ArrayLike, min_area: int) -> tuple[NDArray[np.bool_], int]:
    """Largest 8-connected component of ``mask``, lightly opened, holes filled.

    Parameters
    ----------
    mask : (H, W) array_like of bool
        Input silhouette, True = hand.  Not modified.
    min_area : int
        Fewer hand pixels than this after cleaning raise :class:`SilhouetteError`.

    Returns
    -------
    cleaned : (H, W) ndarray of bool
        The largest component after a 3x3 opening (which removes one-pixel
        spikes of boundary noise), with its holes filled.
    blobs : int
        Number of 8-connected components of the *input* mask.

    Raises
    ------
    SilhouetteError
        ``"no hand: N pixels"`` when fewer than ``min_area`` pixels remain.
        (A mask that fills the frame is caught by :func:`extract_features`.)
    """
    mask = _check_mask(mask)
    out = np.zeros(mask.shape, dtype=bool)
    if not mask.any():
        raise SilhouetteError("no hand: 0 pixels")
    box = _bbox(mask, 1)
    sub = mask[box]
    blobs = int(label(sub, connectivity=2, return_num=True)[1])
    opened = ndimage.binary_opening(sub, _EIGHT)
    labels, n = ndimage.label(opened, structure=_EIGHT)
    if n == 0:
        raise SilhouetteError(f"no hand: {int(sub.sum())} pixels, none survive a 3x3 opening")
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    largest = labels == int(np.argmax(sizes))
    # fill holes: background components (4-connected) that do not reach the box edge
    background, _ = ndimage.label(~largest)
    outer = np.unique(
        np.concatenate([background[0], background[-1], background[:, 0], background[:, -1]])
    )
    out[box] = ~np.isin(background, outer[outer > 0])
    area = int(out.sum())
    if area < min_area:
        raise SilhouetteError(f"no hand: {area} pixels (at least {min_area} needed)")
    return out, blobs


# --------------------------------------------------------------------------- skeleton graph


class _Graph:
    """Skeleton as a multigraph: nodes are end points and branch-point clusters.

    Private working structure of :func:`extract_features`; never escapes it.
    Edge ``e`` joins ``ends[e] = (a, b)`` along the pixel path ``paths[e]``
    (indices into the skeleton pixel list, from node ``a`` to node ``b``).
    """

    def __init__(self, n_nodes: int, node_pixel: list[int]) -> None:
        self.node_pixel = node_pixel
        self.incident: list[set[int]] = [set() for _ in range(n_nodes)]
        self.ends: dict[int, tuple[int, int]] = {}
        self.paths: dict[int, list[int]] = {}
        self._next = 0

    def add(self, a: int, b: int, path: list[int]) -> None:
        if a == b:  # a loop inside the skeleton; a filled silhouette has none worth keeping
            return
        e = self._next
        self._next += 1
        self.ends[e] = (a, b)
        self.paths[e] = path
        self.incident[a].add(e)
        self.incident[b].add(e)

    def remove(self, e: int) -> None:
        a, b = self.ends.pop(e)
        del self.paths[e]
        self.incident[a].discard(e)
        self.incident[b].discard(e)

    def degree(self, node: int) -> int:
        return len(self.incident[node])

    def path_from(self, e: int, node: int) -> list[int]:
        """Pixel path of edge ``e`` starting at ``node``."""
        return self.paths[e] if self.ends[e][0] == node else self.paths[e][::-1]

    def merge(self, node: int) -> None:
        """Join the two edges at a node of degree 2 into one."""
        e1, e2 = self.incident[node]
        p1 = self.path_from(e1, node)[::-1]  # ... -> node
        p2 = self.path_from(e2, node)  # node -> ...
        a = self.ends[e1][0] if self.ends[e1][1] == node else self.ends[e1][1]
        b = self.ends[e2][0] if self.ends[e2][1] == node else self.ends[e2][1]
        self.remove(e1)
        self.remove(e2)
        self.add(a, b, p1 + p2[1:] if p1[-1] == p2[0] else p1 + p2)

    def merge_all(self) -> None:
        for node in range(len(self.incident)):
            if self.degree(node) == 2:
                self.merge(node)


def _skeleton_graph(
    skel: NDArray[np.bool_], dist: NDArray[np.float64]
) -> tuple[_Graph, NDArray[np.intp], NDArray[np.intp]]:
    """Trace the skeleton into a :class:`_Graph` (8-connectivity).

    Pixels with one neighbour are end nodes; 8-connected clusters of pixels with
    three or more neighbours are branch nodes (one node per cluster, placed at
    its pixel of largest ``dist``).  Returns the graph and the skeleton pixels'
    rows and columns.
    """
    rr, cc = np.nonzero(skel)
    n = rr.size
    h, w = skel.shape
    index = np.full((h + 2, w + 2), -1, dtype=np.intp)
    index[rr + 1, cc + 1] = np.arange(n)
    nbrs = index[rr[:, None] + 1 + _OFFSETS[:, 0], cc[:, None] + 1 + _OFFSETS[:, 1]]
    deg = (nbrs >= 0).sum(axis=1)

    junction = np.zeros(skel.shape, dtype=bool)
    junction[rr[deg >= 3], cc[deg >= 3]] = True
    clusters, n_clusters = ndimage.label(junction, structure=_EIGHT)
    node_of = clusters[rr, cc] - 1  # -1 for pixels that are not in a branch cluster
    ends = np.flatnonzero(deg == 1)
    node_of[ends] = n_clusters + np.arange(ends.size)

    node_pixel = [0] * (n_clusters + ends.size)
    if n_clusters:
        jp = np.flatnonzero(node_of >= 0)
        jp = jp[node_of[jp] < n_clusters]
        order = jp[np.lexsort((-dist[rr[jp], cc[jp]], node_of[jp]))]
        first = np.unique(node_of[order], return_index=True)[1]
        for k, p in zip(node_of[order[first]].tolist(), order[first].tolist(), strict=True):
            node_pixel[k] = p
    for k, p in enumerate(ends.tolist()):
        node_pixel[n_clusters + k] = p

    graph = _Graph(len(node_pixel), node_pixel)
    nb = [[x for x in row if x >= 0] for row in nbrs.tolist()]
    node = node_of.tolist()
    seen = [False] * n

    def walk(start: int, first: int) -> list[int]:
        path = [start]
        prev, cur = start, first
        while node[cur] < 0:  # a pixel with exactly two neighbours
            seen[cur] = True
            path.append(cur)
            nxt = nb[cur][0] if nb[cur][0] != prev else nb[cur][-1]
            prev, cur = cur, nxt
        path.append(cur)
        return path

    for p in ends.tolist():
        if not seen[p]:
            seen[p] = True
            path = walk(p, nb[p][0])
            seen[path[-1]] = True
            graph.add(node[p], node[path[-1]], path)
    for p in np.flatnonzero(deg >= 3).tolist():
        for q in nb[p]:
            if node[q] < 0 and not seen[q]:
                path = walk(p, q)
                graph.add(node[p], node[path[-1]], path)
    graph.merge_all()
    return graph, rr, cc


def _prune(
    graph: _Graph, rr: NDArray[np.intp], cc: NDArray[np.intp], dist: NDArray, min_extent: float
) -> None:
    """Remove spurs that stick out of the maximal disc at their branch point by < ``min_extent``.

    A spur from leaf ``p`` to branch node ``q`` reaches ``|p - q| + d(p)`` px from
    ``q`` (``d`` = distance to the background), the disc at ``q`` only ``d(q)``:
    their difference is how far the silhouette bulges out along the spur.  A
    one-pixel bump on the palm boundary grows a long skeleton spur but bulges
    ~1 px; a finger bulges by its length.  The least salient spur is removed
    first and the graph re-merged, until none is under ``min_extent``.
    """
    d, r, c = dist[rr, cc].tolist(), rr.tolist(), cc.tolist()
    pixel = graph.node_pixel
    while True:
        best, best_extent = -1, min_extent
        for e, (a, b) in graph.ends.items():
            da, db = graph.degree(a), graph.degree(b)
            if da == 1 and db >= 3:
                p, q = pixel[a], pixel[b]
            elif db == 1 and da >= 3:
                p, q = pixel[b], pixel[a]
            else:
                continue
            extent = math.hypot(r[p] - r[q], c[p] - c[q]) + d[p] - d[q]
            if extent < best_extent:
                best, best_extent = e, extent
        if best < 0:
            return
        hubs = [x for x in graph.ends[best] if graph.degree(x) >= 3]
        graph.remove(best)
        for hub in hubs:
            if graph.degree(hub) == 2:
                graph.merge(hub)


# --------------------------------------------------------------------------- widths and cuts


def _exits(
    mask: NDArray[np.bool_],
    points: NDArray[np.float64],
    dirs: NDArray[np.float64],
    steps: int,
    step: float = 1.0,
    skip: NDArray[np.intp] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Number of ``step``-px steps from ``points`` along ``dirs`` to the first outside sample.

    ``points`` and ``dirs`` are (N, 2), row-col, ``dirs`` unit vectors.  Samples
    are rounded to the nearest pixel; one outside the image counts as outside.
    The first ``skip`` (N,) samples of each ray are known to be inside and are
    not looked at; then ``steps`` samples are.  Returns the counts (``skip +
    steps + 1`` where no sample leaves the mask) and whether the first outside
    sample lies off the image.
    """
    h, w = mask.shape
    offset = np.zeros(len(points), dtype=np.intp) if skip is None else skip
    t = step * (offset[:, None] + np.arange(1, steps + 1, dtype=float))
    r = np.rint(points[:, None, 0] + t * dirs[:, None, 0]).astype(np.intp)
    c = np.rint(points[:, None, 1] + t * dirs[:, None, 1]).astype(np.intp)
    in_image = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    inside = in_image.copy()
    inside[inside] = mask[r[inside], c[inside]]
    outside = ~inside
    first = np.argmax(outside, axis=1)
    left = outside.any(axis=1)
    off_image = left & ~in_image[np.arange(len(first)), first]
    return (offset + np.where(left, first + 1, steps + 1)).astype(float), off_image


def _directions(path: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """Unit skeleton directions (N, 2), row-col, from the chord ``i - k`` -> ``i + k`` (eq. 2.2)."""
    n = len(path)
    i = np.arange(n)
    chord = path[np.minimum(i + k, n - 1)] - path[np.maximum(i - k, 0)]
    norm = np.hypot(chord[:, 0], chord[:, 1])
    # a one-pixel path has no direction; any unit vector does
    return np.where(norm[:, None] > 0, chord / np.where(norm > 0, norm, 1.0)[:, None], [1.0, 0.0])


def _widths(
    mask: NDArray[np.bool_],
    points: NDArray[np.float64],
    dirs: NDArray[np.float64],
    steps: int,
    radius: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Silhouette width (px) through ``points`` perpendicular to ``dirs`` (eq. 2.2's ``θ``).

    ``w = s+ + s- - 1`` with ``s±`` the step of the first outside pixel each
    way, i.e. the number of mask pixels on the perpendicular chord.  Also
    returns, per point, whether the chord ends at the image border (where the
    silhouette is cut off by the frame and ``w`` is too small).  With the
    points' distances to the background ``radius`` (integer points only), the
    search starts at that distance, where the chord is sure to be inside; each
    side is followed ``steps`` px further, so wider chords come out clipped.
    """
    normal = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
    skip = None if radius is None else np.maximum(np.floor(radius - 1.0), 0).astype(np.intp)
    both, off = _exits(
        mask,
        np.vstack([points, points]),
        np.vstack([normal, -normal]),
        steps,
        skip=None if skip is None else np.concatenate([skip, skip]),
    )
    n = len(points)
    return both[:n] + both[n:] - 1.0, off[:n] | off[n:]


def _cut_index(
    width: NDArray[np.float64], start: int, threshold: float, min_points: int
) -> int | None:
    """First 0-based ``i`` with ``(i - start) * w[i] / sum(w[start:i]) > threshold`` (eq. 2.1).

    The walk starts at ``start`` and no cut comes before ``start + min_points``.
    """
    width = width[start:]
    if len(width) <= min_points:
        return None
    before = np.cumsum(width)[:-1]  # before[i - 1] = sum(w[:i])
    i = np.arange(1, len(width))
    hit = np.flatnonzero((i * width[1:] > threshold * before) & (i >= min_points))
    return start + int(hit[0]) + 1 if hit.size else None


def _fingertip(
    mask: NDArray[np.bool_], path: NDArray[np.float64], first: int, last: int, radius: float
) -> NDArray[np.float64]:
    """The fingertip (row-col): the finger's axis followed out to the silhouette boundary.

    It is the last silhouette pixel on the finger's axis.  The axis is the
    least-squares line through the skeleton points
    ``path[first .. last]`` (the finger's body, away from the skeleton end,
    which thinning often bends toward a corner of the fingertip); the march
    starts at the projection of ``path[first]`` and goes toward ``path[0]``.
    """
    body = path[first : last + 1]
    if len(body) < 2:
        return path[0]
    centre = body.mean(axis=0)
    d = np.linalg.svd(body - centre, full_matrices=False)[2][0]
    if (path[0] - path[last]) @ d < 0:
        d = -d
    q = centre + ((path[first] - centre) @ d) * d
    r, c = np.rint(q).astype(np.intp)
    if not (0 <= r < mask.shape[0] and 0 <= c < mask.shape[1] and mask[r, c]):
        q = path[first]
    reach = float(np.hypot(*(path[0] - q))) + 2.0 * radius + 4.0
    n = _exits(mask, q[None], d[None], int(np.ceil(2.0 * reach)), step=0.5)[0][0]
    return np.rint(q + 0.5 * (n - 1.0) * d)  # the last pixel still inside


def _uv(rc: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.ascontiguousarray(rc[..., ::-1], dtype=float)
    out.flags.writeable = False
    return out


def _frozen(a: NDArray) -> NDArray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def _protrusion(
    mask: NDArray[np.bool_],
    path: NDArray[np.float64],
    width: NDArray[np.float64],
    first: int,
    stop: int,
    tip: NDArray[np.float64],
    steps: int,
) -> Protrusion:
    """Protrusion with axis ``tip, path[first], ..., path[stop]`` (row-col) and its widths."""
    piece, w = path[first : stop + 1], width[first : stop + 1]
    gap = piece[0] - tip
    norm = float(np.hypot(*gap))
    if norm >= 0.5:
        w_tip = _widths(mask, tip[None], (gap / norm)[None], steps)[0]
        piece, w = np.vstack([tip, piece]), np.concatenate([w_tip, w])
    seg = np.diff(piece, axis=0)
    return Protrusion(
        tip=_uv(piece[0]),
        base=_uv(piece[-1]),
        axis=_uv(piece),
        width=_frozen(w.astype(float)),
        length=float(np.hypot(seg[:, 0], seg[:, 1]).sum()),
    )


def _leading(flags: NDArray[np.bool_]) -> int:
    """Number of leading True values of ``flags``."""
    return int(np.argmin(flags)) if not flags.all() else len(flags)


_SIDES = ("top", "bottom", "left", "right")


def close_border_gap(hand: NDArray[np.bool_], gap: int) -> tuple[NDArray[np.bool_], str | None]:
    """``hand`` (H, W) extended to the image border it stops at most ``gap`` px short of,
    when it touches none (see :attr:`FeatureConfig.border_gap`), and the side extended
    (``'top'``, ``'bottom'``, ``'left'``, ``'right'``; None and ``hand`` itself when it
    touches a border already, or no border is that near)."""
    if gap <= 0 or hand[0].any() or hand[-1].any() or hand[:, 0].any() or hand[:, -1].any():
        return hand, None
    rows, cols = np.nonzero(hand)
    if rows.size == 0:
        return hand, None
    h, w = hand.shape
    first = (rows.min(), h - 1 - rows.max(), cols.min(), w - 1 - cols.max())
    lines = (hand[rows.min()], hand[rows.max()], hand[:, cols.min()], hand[:, cols.max()])
    near = [i for i in range(4) if first[i] <= gap]
    if not near:
        return hand, None
    side = max(near, key=lambda i: (int(np.count_nonzero(lines[i])), -first[i]))
    out = hand.copy()
    n = int(first[side])
    if side == 0:
        out[:n] = lines[0]
    elif side == 1:
        out[h - n :] = lines[1]
    elif side == 2:
        out[:, :n] = lines[2][:, None]
    else:
        out[:, w - n :] = lines[3][:, None]
    return out, _SIDES[side]


def _border_side(p: NDArray[np.float64], shape: tuple[int, int], margin: float) -> str | None:
    """Nearest image border of row-col point ``p`` if within ``margin`` px, else None."""
    h, w = shape
    gaps = np.array([p[0], h - 1 - p[0], p[1], w - 1 - p[1]])
    side = int(np.argmin(gaps))
    return _SIDES[side] if gaps[side] <= margin else None


# --------------------------------------------------------------------------- main entry


def extract_features(
    mask: ArrayLike,
    previous_wrist: ArrayLike | None = None,
    config: FeatureConfig = FeatureConfig(),  # noqa: B008 - frozen, so a safe default
) -> Features:
    """Protrusion features, the arm and the wrist of a hand silhouette (thesis sec. 2.3).

    Parameters
    ----------
    mask : (H, W) array_like of bool
        Silhouette, True = hand; the arm may enter from an image border.  Not
        modified.
    previous_wrist : (2,) array_like of float, optional
        The previous frame's wrist ``(u, v)`` px, for fig. 2.9's fallback.
    config : FeatureConfig
        Thresholds.

    Returns
    -------
    Features
        See :class:`Features`.  The wrist is, in order of preference: the cut of
        the arm branch (eq. 2.1 with ``arm_threshold``); the skeleton point
        nearest ``previous_wrist`` (fig. 2.9); without a previous wrist, the
        point of the arm branch where the width grows fastest
        (``w(i + k) - w(i - k)`` largest); None when there is no arm branch and
        no previous wrist.  ``wrist_from_fallback`` is True for all but the first.

    Raises
    ------
    SilhouetteError
        When the mask holds no usable hand: fewer than ``config.min_area``
        pixels, or more than ``config.max_fill`` of the frame.
    ValueError
        When ``mask`` is not 2-D or ``previous_wrist`` is not a finite (2,) point.
    """
    mask = _check_mask(mask)
    if previous_wrist is not None:
        previous_wrist = np.asarray(previous_wrist, dtype=float)
        if previous_wrist.shape != (2,) or not np.all(np.isfinite(previous_wrist)):
            raise ValueError(
                f"expected previous_wrist as a finite (u, v) of shape (2,), got {previous_wrist!r}"
            )
    shape = mask.shape
    filled = np.count_nonzero(mask) / mask.size
    if filled > config.max_fill:
        raise SilhouetteError(f"{FILLS_FRAME} ({filled:.0%} of {shape[0]}x{shape[1]} pixels)")
    hand, blobs = clean_mask(mask, config.min_area)
    notes: list[str] = []
    if blobs > 1:
        notes.append(f"{blobs} blobs in the mask; kept the largest")
    hand, extended = close_border_gap(hand, config.border_gap)
    if extended:
        notes.append(f"the hand stopped short of the {extended} border; extended to it")
    area = int(np.count_nonzero(hand))
    min_len = config.min_branch_fraction * np.sqrt(area)
    k = config.width_step

    # Work in the hand's bounding box (+1 px of background where there is room).
    box = _bbox(hand, 1)
    sub = hand[box]
    origin = np.array([box[0].start, box[1].start], dtype=float)
    dist = ndimage.distance_transform_edt(sub)
    # Each side of a width chord is searched this far past the point's own radius:
    # enough for eq. 2.1 to see a finger or the arm widen into the palm.
    steps = int(np.ceil(dist.max())) + 4

    # Extend the silhouette past the image border by edge replication before thinning,
    # so that the arm's skeleton runs into the border (a cut-off rectangle would fork).
    edges = (sub[0], sub[-1], sub[:, 0], sub[:, -1])  # top, bottom, left, right
    edge_dist = (dist[0], dist[-1], dist[:, 0], dist[:, -1])
    pads = [
        int(np.ceil(d[e].max())) + 2 if e.any() else 0
        for e, d in zip(edges, edge_dist, strict=True)
    ]
    if any(pads):
        (t, b, l, r), (h, w) = pads, sub.shape
        skel = skeletonize(np.pad(sub, ((t, b), (l, r)), mode="edge"))[t : t + h, l : l + w]
    else:
        skel = skeletonize(sub)

    graph, rr, cc = _skeleton_graph(skel, dist)
    _prune(graph, rr, cc, dist, min_len)
    pruned = np.zeros(sub.shape, dtype=bool)
    for path in graph.paths.values():
        pruned[rr[path], cc[path]] = True
    if not graph.paths:  # a blob thinned to an isolated point or cluster
        pruned = skel.copy()

    # Terminal branches, each as a path starting at its leaf (a single-line skeleton
    # gives two, one from each end).
    branches: list[NDArray[np.float64]] = []
    for e, (a, b) in graph.ends.items():
        for leaf in (a, b):
            if graph.degree(leaf) == 1:
                p = np.asarray(graph.path_from(e, leaf))
                branches.append(np.stack([rr[p], cc[p]], axis=1).astype(float))
    if branches:
        points = np.vstack(branches)
        dirs = np.vstack([_directions(b, k) for b in branches])
        rows, cols = points.astype(np.intp).T
        all_w, all_off = _widths(sub, points, dirs, steps, dist[rows, cols])
        splits = np.cumsum([len(b) for b in branches])[:-1]
        widths, at_border = np.split(all_w, splits), np.split(all_off, splits)
    else:
        widths, at_border = [], []

    # The arm: a branch whose leaf touches the border; prefer the bottom, then the widest.
    sides = [_border_side(b[0] + origin, shape, config.border_margin) for b in branches]
    border = [i for i, s in enumerate(sides) if s is not None]
    arm_index: int | None = None
    if border:
        bottom = [i for i in border if sides[i] == "bottom"]

        def start_width(i: int) -> float:
            return float(np.mean(widths[i][: k + 1]))

        arm_index = max(bottom or border, key=start_width)
        for side in sorted({sides[i] for i in border if i != arm_index}):
            notes.append(f"hand touches the {side} border")
    elif branches:
        notes.append("no skeleton branch reaches the image border: no arm")

    protrusions: list[Protrusion] = []
    for i, (path, w) in enumerate(zip(branches, widths, strict=True)):
        if i == arm_index:
            continue
        # Walk from past the fingertip's rounded cap: there the distance to the
        # background still grows with the distance walked, and chords through the
        # cap, far narrower than the finger, would make the mean of eq. 2.1 small.
        lens = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        rows, cols = path.astype(np.intp).T
        truncated = _leading(at_border[i])
        start = max(truncated, _leading(lens < dist[rows, cols]))
        cut = _cut_index(w, start, config.finger_threshold, config.min_points)
        if cut is None:
            continue  # never widens into a palm: not a protrusion (e.g. a spur inside it)
        if truncated:  # cut off by the frame: the tip is where it leaves the image
            first, tip = 0, path[0]
        else:  # the finger's body: from past the skeleton end to a radius before the cut
            radius = 0.5 * float(np.median(w[start:cut]))
            first = min(max(start, int(np.searchsorted(lens, 1.5 * radius))), cut)
            reach = int(np.searchsorted(lens, lens[first] + 4.0 * radius))
            last = min(cut - int(np.ceil(radius)), reach)
            if last - first < 2:  # a short finger: all of it
                first, last = start, cut - 1
            tip = _fingertip(sub, path, first, last, radius)
        piece = _protrusion(sub, path, w, first, cut, tip, steps)
        # a finger is longer than wide; a wedge cut from a corner of the palm, whose
        # width grows steadily (eq. 2.1's ratio creeps up to 2), is not
        wide = float(np.percentile(w[start:cut], 90))
        if piece.length >= min_len and piece.length > config.min_aspect * wide:
            protrusions.append(_shift(piece, origin))

    wrist_rc: NDArray[np.float64] | None = None
    fallback = False
    if arm_index is not None:
        start = _leading(at_border[arm_index])
        cut = _cut_index(widths[arm_index], start, config.arm_threshold, config.min_points)
        if cut is not None:
            wrist_rc = branches[arm_index][cut]
    if wrist_rc is None and previous_wrist is not None:  # fig. 2.9
        fallback = True
        sr, sc = np.nonzero(pruned)
        target = previous_wrist[::-1] - origin
        j = int(np.argmin((sr - target[0]) ** 2 + (sc - target[1]) ** 2))
        wrist_rc = np.array([sr[j], sc[j]], dtype=float)
        notes.append("no wrist cut; wrist = skeleton point nearest the previous wrist")
    elif wrist_rc is None and arm_index is not None:
        fallback = True
        path, w = branches[arm_index], widths[arm_index]
        if len(path) > 2 * k:
            slope = w[2 * k :] - w[: -2 * k]  # w(i + k) - w(i - k) for i = k .. K-1-k
            wrist_rc = path[k + int(np.argmax(slope))]
        else:
            wrist_rc = path[-1]
        notes.append("no wrist cut and no previous wrist; wrist where the arm widens fastest")
    arm: Protrusion | None = None
    if arm_index is not None and wrist_rc is not None:
        path, w = branches[arm_index], widths[arm_index]
        stop = int(np.argmin(np.hypot(*(path - wrist_rc).T)))
        arm = _shift(_protrusion(sub, path, w, 0, stop, path[0], steps), origin)

    wrist = None if wrist_rc is None else _uv(wrist_rc + origin)
    arm_direction = None
    if arm is not None and wrist is not None:
        v = arm.tip - wrist
        norm = float(np.hypot(*v))
        if norm > 0:
            arm_direction = _frozen(v / norm)

    full_skel = np.zeros(shape, dtype=bool)
    full_skel[box] = pruned
    return Features(
        protrusions=tuple(protrusions),
        wrist=wrist,
        wrist_from_fallback=fallback,
        arm=arm,
        arm_direction=arm_direction,
        skeleton_bits=_frozen(np.packbits(full_skel)),
        mask_bits=_frozen(np.packbits(hand)),
        image_shape=(int(shape[0]), int(shape[1])),
        blobs=blobs,
        notes=tuple(notes),
    )


def _shift(p: Protrusion, origin_rc: NDArray[np.float64]) -> Protrusion:
    """``p`` (computed in the bounding box) in full-image ``(u, v)``."""
    o = origin_rc[::-1]
    return Protrusion(
        tip=_frozen(p.tip + o),
        base=_frozen(p.base + o),
        axis=_frozen(p.axis + o),
        width=p.width,
        length=p.length,
    )
