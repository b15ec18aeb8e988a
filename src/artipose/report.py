"""``report.html``: one self-contained page that shows a run frame by frame.

:func:`write_report` writes a :class:`Report` as one HTML file that needs nothing else:
no network, no external script, style sheet, font or image. Images are embedded as
base64 PNG ``data:`` URIs, the data as inline JSON (``<script type="application/json"
id="report-data">``), and a small inline script draws the ranges as inline SVG. The page
shows

* the title, a free-text note and a table of headline numbers (:attr:`Report.summary`);
* the input with the model overlaid, one frame at a time, chosen with a slider
  (``<input type="range" id="frame">``, also the arrow keys, Home and End), with the
  frame's caption and its table of hypotheses;
* the ranges of lengths and angles over time (:class:`RangeSeries`), one small chart a
  series, grouped under their :attr:`RangeSeries.group`, with a vertical marker at the
  shown frame (clicking a chart shows the frame nearest to the click);
* the beam tree and any other figures.

:func:`report_from_track` builds the :class:`Report` of a stage-1 run (``artipose track``
writes it as ``report.html`` beside its other outputs). Stage 2 (length and angle bounds
per region) fills :attr:`Report.ranges` with one :class:`RangeSeries` a parameter, its
regions as the columns of ``lower`` / ``upper``.

Overlays given as arrays are shrunk to at most ``max_width`` px wide and stored as
palette PNGs (lossless up to 256 colours); ``stride`` keeps every ``stride``-th frame
only, for long sequences (the ranges always keep every frame).

The page's JSON (for tests and tools that read a written page): ``title``; ``frames``,
one ``{index, src, caption}`` per shown frame (``src`` a ``data:image/png;base64,`` URI
or null); ``ranges``, one ``{name, unit, group, frames, regions, lower, upper, truth,
estimate}`` per series with ``lower`` / ``upper`` as (T, R) nested lists (R =
``regions``, 1 for (T,) input) and ``truth`` / ``estimate`` as (T,) lists or null;
``hypotheses``, per shown frame its rows (empty when the report has none). NaN and ±inf
are null.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .hand import FINGERS, FLEXION_NAMES

__all__ = [
    "MAX_REPORT_FRAMES",
    "ReportFrame",
    "RangeSeries",
    "Report",
    "write_report",
    "render_report",
    "png_bytes",
    "report_stride",
    "report_from_track",
]

MAX_REPORT_FRAMES = 200
""":func:`report_stride` keeps at most this many frames of a sequence in the page."""

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_DATA_ID = "report-data"

Value = str | int | float | bool | None
"""A cell of the summary or hypotheses tables."""


# ----------------------------------------------------------------------------- the API


@dataclass(frozen=True)
class ReportFrame:
    """One frame of the page.

    ``index``: the frame number (the x value of the range charts' marker; frame numbers
    of a report strictly increase). ``image``: the overlay, an (H, W) grey or (H, W, 3|4)
    RGB(A) uint8 array, PNG bytes, or None (the page says "no image"). ``caption``: a
    short text shown under the image (line breaks kept).
    """

    index: int
    image: NDArray[np.uint8] | bytes | None
    caption: str = ""


@dataclass(frozen=True)
class RangeSeries:
    """A named quantity bounded per frame, drawn as a band over time.

    ``frames``: (T,) frame numbers (integers, strictly increasing). ``lower``, ``upper``:
    (T,) bounds, or (T, R) with one column per region / hypothesis (each drawn as its own
    band, e.g. the depth-flip regions of stage 2); NaN or ±inf where a frame (or region)
    has no bound, drawn as a gap. Where both are finite, ``lower <= upper``.
    ``truth``, ``estimate``: optional (T,) values drawn as lines (NaN: no value).
    ``unit``: shown after the name (e.g. ``'px'``, ``'deg'``). ``group``: the heading the
    chart is shown under (e.g. ``'lengths (px)'``, ``'angles (deg)'``); series of a group
    share nothing but the heading. The (group, name) pairs of a report are unique. The
    series' frames need not be the report's frames: every chart spans the frame numbers
    of all series and frames, so the charts line up.
    """

    name: str
    frames: ArrayLike
    lower: ArrayLike
    upper: ArrayLike
    truth: ArrayLike | None = None
    estimate: ArrayLike | None = None
    unit: str = ""
    group: str = ""


@dataclass(frozen=True)
class Report:
    """Everything :func:`write_report` puts on the page.

    ``title``: the page's heading. ``frames``: the frames the slider steps through
    (:class:`ReportFrame`, at least one). ``summary``: headline numbers, one table row
    an item; values are numbers, strings, None, or a dict or list of those (shown
    inline). ``notes``: a paragraph under the title (plain text, e.g. the overlay's
    colours). ``ranges``: the series of the range charts (:class:`RangeSeries`).
    ``hypotheses``: empty, or one list of rows per frame of ``frames`` (same order); a
    row maps column names to cell values (number, string, bool or None; numbers are
    shown to 4 significant digits, True as a tick), the table's columns are the union
    of the frame's row keys in first-seen order. ``beam_tree``:
    a PNG (bytes or a path) or None. ``figures``: more PNG figures, caption to PNG
    (bytes or a path), shown after the beam tree.
    """

    title: str
    frames: Sequence[ReportFrame]
    summary: Mapping[str, Any] = field(default_factory=dict)
    notes: str = ""
    ranges: Sequence[RangeSeries] = ()
    hypotheses: Sequence[Sequence[Mapping[str, Value]]] = ()
    beam_tree: bytes | str | os.PathLike[str] | None = None
    figures: Mapping[str, bytes | str | os.PathLike[str]] = field(default_factory=dict)


# ----------------------------------------------------------------------------- images


def png_bytes(image: NDArray | bytes, *, max_width: int | None = 480) -> bytes:
    """PNG bytes of an overlay, small: shrunk (area-averaged) to at most ``max_width``
    px wide (None: any width) and stored with a palette when it has at most 256 colours
    (lossless), else quantised to 256 colours (median cut).

    ``image``: (H, W) grey or (H, W, 3|4) uint8 (alpha dropped), or PNG bytes (kept as
    they are unless wider than ``max_width``). Raises ValueError for anything else.
    """
    from PIL import Image

    if isinstance(image, (bytes, bytearray, memoryview)):
        data = bytes(image)
        if not data.startswith(_PNG_SIGNATURE):
            raise ValueError("image: bytes that are not a PNG file")
        try:
            with Image.open(io.BytesIO(data)) as im:
                im.load()
                if max_width is None or im.width <= max_width:
                    return data
                pil = im.convert("RGB")
        except (OSError, SyntaxError) as err:
            raise ValueError(f"image: broken PNG ({err})") from None
    else:
        arr = np.asarray(image)
        if arr.dtype != np.uint8:
            raise ValueError(f"image: expected uint8, got {arr.dtype}")
        if arr.ndim == 3 and arr.shape[2] in (3, 4):
            arr = arr[:, :, :3]
        elif arr.ndim != 2:
            raise ValueError(f"image: expected shape (H, W) or (H, W, 3), got {arr.shape}")
        if arr.shape[0] == 0 or arr.shape[1] == 0:
            raise ValueError(f"image: empty, shape {arr.shape}")
        pil = Image.fromarray(np.ascontiguousarray(arr), "L" if arr.ndim == 2 else "RGB")
    if max_width is not None:
        if max_width < 1:
            raise ValueError(f"max_width must be >= 1, got {max_width}")
        if pil.width > max_width:
            height = max(1, round(pil.height * max_width / pil.width))
            pil = pil.resize((max_width, height), Image.Resampling.BOX)
    if pil.mode == "RGB":
        pil = _palette(pil)
    buf = io.BytesIO()
    pil.save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def _palette(pil: Any) -> Any:
    """A Pillow 'P' image of an RGB image: exact with <= 256 colours, else quantised."""
    from PIL import Image

    colours = pil.getcolors(256)
    if colours is None:
        return pil.quantize(256, method=Image.Quantize.MEDIANCUT)
    flat = [c for _, rgb in colours for c in rgb]
    table = Image.new("P", (1, 1))
    table.putpalette(flat)
    return pil.quantize(palette=table, dither=Image.Dither.NONE)


def _read_png(what: str, source: bytes | str | os.PathLike[str]) -> bytes:
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
    elif isinstance(source, (str, os.PathLike)):
        try:
            data = Path(source).read_bytes()
        except OSError as err:
            raise ValueError(f"{what}: cannot read {os.fspath(source)}: {err}") from None
    else:
        raise ValueError(f"{what}: expected PNG bytes or a path, got {type(source).__name__}")
    if not data.startswith(_PNG_SIGNATURE):
        raise ValueError(f"{what}: not a PNG file")
    return data


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def report_stride(frames: int, max_frames: int = MAX_REPORT_FRAMES) -> int:
    """The smallest stride that keeps at most ``max_frames`` of ``frames`` frames."""
    if max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    return max(1, math.ceil(frames / max_frames))


# ----------------------------------------------------------------------------- checks


def _finite_or_none(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _series_json(s: RangeSeries, where: str) -> dict[str, Any]:
    """The page's JSON of one series: bounds always (T, R) nested lists, None for NaN."""
    if not isinstance(s, RangeSeries):
        raise ValueError(f"{where}: expected a RangeSeries, got {type(s).__name__}")
    if not isinstance(s.name, str) or not s.name:
        raise ValueError(f"{where}: name must be a non-empty string")
    where = f"{where} ({s.name!r})"

    def arr(what: str, v: ArrayLike) -> NDArray[np.float64]:
        try:
            return np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {what} is not numeric") from None

    frames = arr("frames", s.frames)
    if frames.ndim != 1 or len(frames) == 0:
        raise ValueError(f"{where}: frames must be 1-D and not empty, got shape {frames.shape}")
    if not np.all(np.isfinite(frames)) or np.any(frames != np.round(frames)):
        raise ValueError(f"{where}: frames must be integers")
    if np.any(np.diff(frames) <= 0):
        raise ValueError(f"{where}: frames must strictly increase")
    t = len(frames)
    lower, upper = arr("lower", s.lower), arr("upper", s.upper)
    if lower.shape != upper.shape:
        raise ValueError(f"{where}: lower {lower.shape} and upper {upper.shape} differ in shape")
    if lower.ndim not in (1, 2) or lower.shape[0] != t or (lower.ndim == 2 and not lower.shape[1]):
        raise ValueError(f"{where}: lower and upper must be ({t},) or ({t}, R), got {lower.shape}")
    both = np.isfinite(lower) & np.isfinite(upper)
    if np.any(lower[both] > upper[both]):
        k = int(np.argwhere(both & (lower > upper))[0][0])
        raise ValueError(f"{where}: lower > upper at frame {int(frames[k])}")
    out: dict[str, Any] = {
        "name": s.name,
        "unit": str(s.unit),
        "group": str(s.group),
        "frames": [int(f) for f in frames],
        "regions": 1 if lower.ndim == 1 else int(lower.shape[1]),
    }
    for what, a in (("lower", lower), ("upper", upper)):
        rows = a.reshape(t, -1)
        out[what] = [[_finite_or_none(float(v)) for v in row] for row in rows]
    for what, v in (("truth", s.truth), ("estimate", s.estimate)):
        if v is None:
            out[what] = None
            continue
        a = arr(what, v)
        if a.shape != (t,):
            raise ValueError(f"{where}: {what} must have shape ({t},), got {a.shape}")
        out[what] = [_finite_or_none(float(x)) for x in a]
    return out


def _cell(where: str, v: Any) -> Value:
    if v is None or isinstance(v, (str, bool)):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return _finite_or_none(float(v))
    if isinstance(v, np.bool_):
        return bool(v)
    raise ValueError(f"{where}: expected a number, string, bool or None, got {type(v).__name__}")


def _hypotheses_json(report: Report, keep: Sequence[int]) -> list[list[dict[str, Value]]]:
    hyps = report.hypotheses
    if len(hyps) == 0:
        return []
    if len(hyps) != len(report.frames):
        raise ValueError(f"hypotheses: {len(hyps)} lists for {len(report.frames)} frames")
    out = []
    for j in keep:
        rows = []
        for i, row in enumerate(hyps[j]):
            if not isinstance(row, Mapping):
                raise ValueError(f"hypotheses[{j}][{i}]: expected a mapping of column to value")
            rows.append({str(k): _cell(f"hypotheses[{j}][{i}][{k!r}]", v) for k, v in row.items()})
        out.append(rows)
    return out


def _fmt(v: Any) -> str:
    """A summary value as text: floats to 4 significant digits, None as a dash."""
    if v is None:
        return "\u2014"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f"{f:.4g}" if math.isfinite(f) else "\u2014"
    if isinstance(v, Mapping):
        return ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple, np.ndarray)):
        items = list(v)
        text = ", ".join(_fmt(x) for x in items[:12])
        return text + (f", \u2026 ({len(items)} in all)" if len(items) > 12 else "")
    return str(v)


# ----------------------------------------------------------------------------- the page

_CSS = """
:root { --fg: #1d232b; --muted: #5b6673; --line: #d5dbe1; --accent: #c62828;
  --band: 31, 119, 180; font-family: system-ui, -apple-system, "Segoe UI", Roboto,
  "DejaVu Sans", sans-serif; color: var(--fg); }
body { margin: 0; background: #f6f7f9; font-size: 14px; line-height: 1.35; }
header, main, section.wide { max-width: 1500px; margin: 0 auto; padding: 0 16px; }
header { padding-top: 12px; }
h1 { font-size: 20px; margin: 4px 0 4px; }
h2 { font-size: 16px; margin: 14px 0 6px; }
h3 { font-size: 13px; margin: 10px 0 4px; color: var(--muted); font-weight: 600; }
p.notes { color: var(--muted); margin: 2px 0 8px; white-space: pre-line; }
table { border-collapse: collapse; background: #fff; }
td, th { border: 1px solid var(--line); padding: 2px 6px; text-align: left;
  vertical-align: top; }
th { background: #eef1f4; font-weight: 600; }
#summary { display: flex; flex-wrap: wrap; gap: 0 16px; align-items: flex-start; }
table.summary th { white-space: nowrap; }
table.summary td { font-variant-numeric: tabular-nums; }
main { display: grid; grid-template-columns: minmax(300px, 560px) minmax(0, 1fr);
  gap: 16px; align-items: start; }
#viewer { position: sticky; top: 0; background: #f6f7f9; padding-bottom: 6px; }
#viewer figure { margin: 0; }
#overlay { display: block; width: 100%; height: auto; max-height: calc(100vh - 150px);
  object-fit: contain; background: #000; image-rendering: pixelated;
  border: 1px solid var(--line); }
#no-image { display: none; padding: 40px 0; text-align: center; background: #ddd;
  color: var(--muted); }
#caption { white-space: pre-line; margin: 4px 0; min-height: 2.7em; }
.controls { display: flex; align-items: center; gap: 6px; margin: 6px 0 2px; }
.controls input[type=range] { flex: 1; min-width: 80px; }
.controls button { font: inherit; padding: 0 8px; }
#frame-label { white-space: nowrap; font-variant-numeric: tabular-nums; }
.hint { color: var(--muted); font-size: 12px; }
.scroll { overflow-x: auto; max-width: 100%; }
#hypotheses-table { font-size: 12px; font-variant-numeric: tabular-nums; }
#hypotheses-table td { text-align: right; white-space: nowrap; }
#hypotheses-table tr.head th { padding-top: 8px; border-top: 1px solid var(--line); }
.charts { display: grid; grid-template-columns: repeat(auto-fill, minmax(260px, 1fr));
  gap: 8px; }
.chart { background: #fff; border: 1px solid var(--line); cursor: crosshair; }
.chart svg { display: block; width: 100%; height: auto; }
.chart text { font-size: 10px; fill: var(--muted); }
.chart text.name { font-size: 11px; fill: var(--fg); font-weight: 600; }
.legend { color: var(--muted); font-size: 12px; margin: 0 0 4px; }
.legend span { display: inline-block; margin-right: 12px; }
.swatch { display: inline-block; width: 18px; height: 9px; vertical-align: middle;
  margin-right: 4px; }
section.wide img { max-width: 100%; height: auto; background: #fff;
  border: 1px solid var(--line); cursor: zoom-in; }
section.wide img.full { max-width: none; cursor: zoom-out; }
@media (max-width: 900px) { main { grid-template-columns: minmax(0, 1fr); }
  #viewer { position: static; max-width: 560px; } }
"""

# The page's script: reads the JSON of #report-data, builds the range charts and keeps
# the shown frame (slider #frame, buttons, keys) in step with the image, the caption,
# the hypotheses table and the charts' markers.
_JS = r"""
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("report-data").textContent);
  var frames = data.frames, ranges = data.ranges, hyps = data.hypotheses;
  var slider = document.getElementById("frame");
  var img = document.getElementById("overlay");
  var noImage = document.getElementById("no-image");
  var caption = document.getElementById("caption");
  var number = document.getElementById("frame-number");
  var position = document.getElementById("frame-position");
  var table = document.getElementById("hypotheses-table");
  var NS = "http://www.w3.org/2000/svg";  // the SVG namespace: a name, not fetched
  var W = 320, H = 132, ML = 46, MR = 8, MT = 18, MB = 20;
  var COLOURS = ["31,119,180", "255,127,14", "148,103,189", "140,86,75", "23,190,207"];
  var markers = [];

  function fmt(v) {
    if (v === null || v === undefined) { return "\u2014"; }
    if (typeof v === "boolean") { return v ? "\u2713" : ""; }
    if (typeof v === "number") {
      if (Number.isInteger(v)) { return String(v); }
      // as Python's "%.4g" (the summary's): 2.706e-05, 0.0001, 1.235e+04
      var r = parseFloat(v.toPrecision(4));
      var e = r === 0 ? 0 : Math.floor(Math.log10(Math.abs(r)) + 1e-12);
      if (e < -4 || e >= 4) {
        return r.toExponential(3).replace(/\.?0+e/, "e").replace(/e([+-])(\d)$/, "e$10$2");
      }
      return String(r);
    }
    return String(v);
  }
  function el(name, attrs, parent) {
    var e = document.createElementNS(NS, name);
    Object.keys(attrs).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (parent) { parent.appendChild(e); }
    return e;
  }
  function text(x, y, s, anchor, cls, parent) {
    var t = el("text", {x: x, y: y, "text-anchor": anchor}, parent);
    if (cls) { t.setAttribute("class", cls); }
    t.textContent = s;
    return t;
  }

  var fmin = Infinity, fmax = -Infinity;
  frames.forEach(function (f) { fmin = Math.min(fmin, f.index); fmax = Math.max(fmax, f.index); });
  ranges.forEach(function (s) {
    fmin = Math.min(fmin, s.frames[0]); fmax = Math.max(fmax, s.frames[s.frames.length - 1]);
  });
  if (fmax <= fmin) { fmin -= 0.5; fmax += 0.5; }
  function sx(f) { return ML + (f - fmin) / (fmax - fmin) * (W - ML - MR); }

  function ticks(a, b, count) {  // round values (1, 2 or 5 times a power of ten) in [a, b]
    var span = b - a;
    if (!(span > 1e-9 * Math.max(Math.abs(a), Math.abs(b))) || !isFinite(span)) { return []; }
    var step = Math.pow(10, Math.floor(Math.log(span / count) / Math.LN10));
    var ratio = span / count / step;
    step *= ratio >= 7.5 ? 10 : ratio >= 3.5 ? 5 : ratio >= 1.5 ? 2 : 1;
    var first = Math.ceil(a / step), last = Math.floor(b / step + 1e-9);
    // a span under the floats' spacing at its values gives no usable step
    if (!isFinite(first) || !isFinite(last) || last - first > 4 * count) { return []; }
    var out = [];
    for (var i = first; i <= last; i++) { out.push(i === 0 ? 0 : i * step); }
    return out;
  }

  function runs(n, ok) {  // maximal [start, end] index runs where ok(i)
    var out = [], start = -1;
    for (var i = 0; i <= n; i++) {
      if (i < n && ok(i)) { if (start < 0) { start = i; } }
      else if (start >= 0) { out.push([start, i - 1]); start = -1; }
    }
    return out;
  }

  function chart(s, parent) {
    var box = document.createElement("div");
    box.className = "chart";
    box.dataset.name = s.name;
    parent.appendChild(box);
    var svg = el("svg", {viewBox: "0 0 " + W + " " + H, role: "img"}, box);
    el("title", {}, svg).textContent = s.name + (s.unit ? " (" + s.unit + ")" : "");
    var vals = [];
    function add(v) { if (v !== null && isFinite(v)) { vals.push(v); } }
    s.lower.forEach(function (row) { row.forEach(add); });
    s.upper.forEach(function (row) { row.forEach(add); });
    if (s.truth) { s.truth.forEach(add); }
    if (s.estimate) { s.estimate.forEach(add); }
    var lo = vals.length ? Math.min.apply(null, vals) : 0;
    var hi = vals.length ? Math.max.apply(null, vals) : 1;
    var pad = hi > lo ? 0.06 * (hi - lo) : Math.max(1, Math.abs(hi) * 0.05);
    lo -= pad; hi += pad;
    function sy(v) { return MT + (hi - v) / (hi - lo) * (H - MT - MB); }
    el("rect", {x: ML, y: MT, width: W - ML - MR, height: H - MT - MB, fill: "#fbfcfd",
      stroke: "#d5dbe1"}, svg);
    text(4, 12, s.name + (s.unit ? " (" + s.unit + ")" : ""), "start", "name", svg);
    ticks(lo, hi, 3).forEach(function (v) {  // value grid, labelled at the left
      var y = sy(v);
      el("line", {x1: ML, x2: W - MR, y1: y, y2: y, stroke: "#e3e8ed", "stroke-width": 0.6},
        svg);
      text(ML - 4, y + 3, fmt(v), "end", null, svg);
    });
    ticks(fmin, fmax, 6).forEach(function (f) {  // whole frames only
      if (Math.abs(f - Math.round(f)) > 1e-9) { return; }
      var x = sx(f);
      el("line", {x1: x, x2: x, y1: MT, y2: H - MB, stroke: "#e3e8ed", "stroke-width": 0.6},
        svg);
      text(x, H - 6, fmt(f), "middle", null, svg);
    });
    var n = s.frames.length;
    var half = Math.max(0.5, 0.35 * (W - ML - MR) / Math.max(1, fmax - fmin));
    for (var r = 0; r < s.regions; r++) {
      var colour = COLOURS[r % COLOURS.length];
      var ok = function (i) { return s.lower[i][r] !== null && s.upper[i][r] !== null; };
      runs(n, ok).forEach(function (run) {
        var top = [], bottom = [];
        for (var i = run[0]; i <= run[1]; i++) {
          var x = sx(s.frames[i]);
          if (run[0] === run[1]) {  // a lone frame: a narrow box
            top.push((x - half) + "," + sy(s.upper[i][r]), (x + half) + "," + sy(s.upper[i][r]));
            bottom.unshift((x + half) + "," + sy(s.lower[i][r]),
                           (x - half) + "," + sy(s.lower[i][r]));
          } else {
            top.push(x + "," + sy(s.upper[i][r]));
            bottom.unshift(x + "," + sy(s.lower[i][r]));
          }
        }
        el("polygon", {points: top.concat(bottom).join(" "), fill: "rgba(" + colour + ",0.28)",
          stroke: "rgba(" + colour + ",0.85)", "stroke-width": 0.8,
          "class": "band"}, svg);
      });
    }
    function line(values, attrs) {
      runs(n, function (i) { return values[i] !== null; }).forEach(function (run) {
        var pts = [];
        for (var i = run[0]; i <= run[1]; i++) { pts.push(sx(s.frames[i]) + "," + sy(values[i])); }
        if (pts.length === 1) {
          var xy = pts[0].split(",");
          el("circle", {cx: xy[0], cy: xy[1], r: 1.6, fill: attrs.stroke}, svg);
        } else {
          attrs.points = pts.join(" ");
          attrs.fill = "none";
          el("polyline", attrs, svg);
        }
      });
    }
    if (s.truth) { line(s.truth, {stroke: "#2e9e44", "stroke-width": 1.3,
      "stroke-dasharray": "4 2", "class": "truth"}); }
    if (s.estimate) { line(s.estimate, {stroke: "#1d232b", "stroke-width": 1.2,
      "class": "estimate"}); }
    var marker = el("line", {x1: sx(fmin), x2: sx(fmin), y1: MT, y2: H - MB,
      stroke: "#c62828", "stroke-width": 1.5, "class": "marker"}, svg);
    markers.push(marker);
    box.addEventListener("click", function (ev) {
      var rect = svg.getBoundingClientRect();
      var x = (ev.clientX - rect.left) / rect.width * W;
      var f = fmin + (x - ML) / (W - ML - MR) * (fmax - fmin);
      var best = 0;
      frames.forEach(function (fr, j) {
        if (Math.abs(fr.index - f) < Math.abs(frames[best].index - f)) { best = j; }
      });
      show(best);
    });
  }

  var host = document.getElementById("range-charts");
  if (host) {
    var groups = {};
    ranges.forEach(function (s) {
      var g = groups[s.group];
      if (!g) {
        var div = document.createElement("div");
        div.className = "group";
        if (s.group) {
          var h = document.createElement("h3");
          h.textContent = s.group;
          div.appendChild(h);
        }
        g = document.createElement("div");
        g.className = "charts";
        div.appendChild(g);
        host.appendChild(div);
        groups[s.group] = g;
      }
      chart(s, g);
    });
  }

  function fillTable(rows) {
    if (!table) { return; }
    table.textContent = "";
    // consecutive rows that share most of their columns form a group with its own header
    // (stage 1's hypotheses, then stage 2's rows per finger), each over its columns' union
    var groups = [];
    rows.forEach(function (row) {
      var keys = Object.keys(row), g = groups[groups.length - 1];
      var shared = g ? keys.filter(function (k) { return g.cols.indexOf(k) >= 0; }).length : 0;
      if (!g || 2 * shared < keys.length) {
        g = {cols: [], rows: []};
        groups.push(g);
      }
      keys.forEach(function (k) { if (g.cols.indexOf(k) < 0) { g.cols.push(k); } });
      g.rows.push(row);
    });
    groups.forEach(function (g, gi) {
      var body = gi === 0 ? null : table.createTBody();
      var head = gi === 0 ? table.createTHead().insertRow() : body.insertRow();
      if (gi > 0) { head.className = "head"; }
      g.cols.forEach(function (c) {
        var th = document.createElement("th");
        th.textContent = c;
        head.appendChild(th);
      });
      body = body || table.createTBody();
      g.rows.forEach(function (row) {
        var tr = body.insertRow();
        g.cols.forEach(function (c) { tr.insertCell().textContent = fmt(row[c]); });
      });
    });
    if (!rows.length) {
      table.createTBody().insertRow().insertCell().textContent = "no hypotheses in this frame";
    }
  }

  var current = -1;
  function show(j) {
    j = Math.max(0, Math.min(frames.length - 1, j | 0));
    var f = frames[j];
    slider.value = String(j);
    slider.setAttribute("aria-valuetext", "frame " + f.index);  // read out, not the position
    if (f.src) {
      img.src = f.src;
      img.alt = "overlay of frame " + f.index;
      img.style.display = "";
      noImage.style.display = "none";
    } else {
      img.removeAttribute("src");
      img.style.display = "none";
      noImage.style.display = "block";
    }
    caption.textContent = f.caption;
    number.textContent = String(f.index);
    position.textContent = "(" + (j + 1) + " of " + frames.length + ")";
    var x = sx(f.index);
    markers.forEach(function (m) { m.setAttribute("x1", x); m.setAttribute("x2", x); });
    if (hyps.length) { fillTable(hyps[j]); }
    current = j;
    document.body.dataset.frame = String(f.index);
  }

  slider.addEventListener("input", function () { show(parseInt(slider.value, 10)); });
  document.getElementById("prev").addEventListener("click", function () { show(current - 1); });
  document.getElementById("next").addEventListener("click", function () { show(current + 1); });
  document.addEventListener("keydown", function (ev) {
    if (ev.target === slider || ev.altKey || ev.ctrlKey || ev.metaKey) { return; }
    var tag = ev.target && ev.target.tagName;
    if (tag === "INPUT" || tag === "TEXTAREA" || tag === "SELECT") { return; }
    // a table box with the focus scrolls with the arrows, as any page does
    if (ev.target.closest && ev.target.closest(".scroll")) { return; }
    var to = {ArrowRight: current + 1, ArrowLeft: current - 1, Home: 0,
              End: frames.length - 1}[ev.key];
    if (to === undefined) { return; }
    ev.preventDefault();
    show(to);
  });
  Array.prototype.forEach.call(document.querySelectorAll("section.wide img"), function (im) {
    im.addEventListener("click", function () { im.classList.toggle("full"); });
  });
  show(0);
  window.reportReady = true;
})();
"""


def _json_script(obj: Any) -> str:
    """JSON safe inside a <script> element (no '<', so no '</script>' or '<!--')."""
    text = json.dumps(obj, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return text.replace("<", "\\u003c").replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")


def render_report(report: Report, *, max_width: int | None = 480, stride: int = 1) -> str:
    """The HTML text of :func:`write_report` (same arguments, nothing written)."""
    if not isinstance(report, Report):
        raise ValueError(f"report: expected a Report, got {type(report).__name__}")
    if not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    frames = list(report.frames)
    if not frames:
        raise ValueError("frames: a report needs at least one frame")
    keep = list(range(0, len(frames), stride))
    page_frames = []
    last: int | None = None
    for j, f in enumerate(frames):
        if not isinstance(f, ReportFrame):
            raise ValueError(f"frames[{j}]: expected a ReportFrame, got {type(f).__name__}")
        if isinstance(f.index, bool) or not isinstance(f.index, (int, np.integer)):
            raise ValueError(f"frames[{j}]: index must be an integer, got {f.index!r}")
        if last is not None and f.index <= last:
            raise ValueError(f"frames[{j}]: index {f.index} after {last}: must increase")
        last = int(f.index)
        if j % stride:
            continue
        try:
            src = None if f.image is None else _data_uri(png_bytes(f.image, max_width=max_width))
        except ValueError as err:
            raise ValueError(f"frames[{j}]: {err}") from None
        page_frames.append({"index": int(f.index), "src": src, "caption": str(f.caption)})
    ranges = [_series_json(s, f"ranges[{i}]") for i, s in enumerate(report.ranges)]
    seen: set[tuple[str, str]] = set()
    for s in ranges:
        key = (s["group"], s["name"])
        if key in seen:
            raise ValueError(f"ranges: {s['name']!r} twice in group {s['group']!r}")
        seen.add(key)
    hyps = _hypotheses_json(report, keep)
    if not isinstance(report.summary, Mapping):
        raise ValueError("summary: expected a mapping of name to value")
    tree = None if report.beam_tree is None else _read_png("beam_tree", report.beam_tree)
    figures = [(str(k), _read_png(f"figures[{k!r}]", v)) for k, v in report.figures.items()]

    esc = html.escape
    data = {"title": str(report.title), "frames": page_frames, "ranges": ranges, "hypotheses": hyps}
    first = page_frames[0]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(str(report.title))}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<header><h1>{esc(str(report.title))}</h1>",
    ]
    if report.notes:
        parts.append(f'<p class="notes">{esc(str(report.notes))}</p>')
    if report.summary:
        cells = [
            f"<th>{esc(str(k))}</th><td>{esc(_fmt(v))}</td>" for k, v in report.summary.items()
        ]
        # up to three tables side by side, wrapping below each other on narrow screens
        per_table = math.ceil(len(cells) / min(3, math.ceil(len(cells) / 6)))
        tables = "".join(
            '<table class="summary">'
            + "".join(f"<tr>{c}</tr>" for c in cells[i : i + per_table])
            + "</table>"
            for i in range(0, len(cells), per_table)
        )
        parts.append(f'<div id="summary">{tables}</div>')
    parts.append("</header><main>")
    src_attr = f' src="{first["src"]}"' if first["src"] else ""
    n = len(page_frames)
    parts += [
        '<section id="viewer"><h2>Frames</h2><figure>',
        f'<img id="overlay"{src_attr} alt="overlay of frame {first["index"]}">',
        '<div id="no-image">no image</div>',
        '<div class="controls">',
        '<button type="button" id="prev" title="previous frame (left arrow)">&#9664;</button>',
        f'<input type="range" id="frame" min="0" max="{n - 1}" step="1" value="0"'
        ' aria-label="frame">',
        '<button type="button" id="next" title="next frame (right arrow)">&#9654;</button>',
        f'<span id="frame-label">frame <b id="frame-number">{first["index"]}</b> '
        f'<span id="frame-position">(1 of {n})</span></span></div>',
        f'<figcaption id="caption">{esc(first["caption"])}</figcaption></figure>',
        '<div class="hint">slider, arrow keys, Home / End; click a chart to go to a frame'
        + (f"; one frame in {stride} shown" if stride > 1 else "")
        + "</div>",
        "</section>",
        '<div id="details">',
    ]
    if hyps:
        parts.append(
            '<section id="hypotheses"><h2>Hypotheses</h2>'
            '<div class="scroll" tabindex="0" aria-label="hypotheses of the shown frame">'
            '<table id="hypotheses-table"></table></div></section>'
        )
    if ranges:
        parts += [
            '<section id="ranges"><h2>Ranges over time</h2><p class="legend">',
            '<span><i class="swatch" style="background:rgba(31,119,180,.35)"></i>'
            "lower\u2013upper (one band a region)</span>",
            '<span><i class="swatch" style="border-top:2px solid #1d232b;height:0"></i>'
            "estimate</span>",
            '<span><i class="swatch" style="border-top:2px dashed #2e9e44;height:0"></i>'
            "truth</span>",
            '<span><i class="swatch" style="border-left:2px solid #c62828;width:0"></i>'
            "shown frame</span></p>",
            '<div id="range-charts"></div></section>',
        ]
    parts.append("</div></main>")
    if tree is not None:
        parts.append(
            '<section class="wide" id="beam-tree"><h2>Beam tree</h2>'
            f'<img src="{_data_uri(tree)}" alt="beam tree"></section>'
        )
    for i, (name, png) in enumerate(figures):
        parts.append(
            f'<section class="wide figure" id="figure-{i}"><h2>{esc(name)}</h2>'
            f'<img src="{_data_uri(png)}" alt="{esc(name)}"></section>'
        )
    parts += [
        f'<script type="application/json" id="{_DATA_ID}">{_json_script(data)}</script>',
        f"<script>{_JS}</script>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def write_report(
    path: str | os.PathLike[str],
    report: Report,
    *,
    max_width: int | None = 480,
    stride: int = 1,
) -> Path:
    """Write ``report`` as one self-contained HTML page at ``path``, atomically (a
    temporary name beside it, then renamed), and return the path.

    ``max_width``: overlays given as arrays (or wider PNGs) are shrunk to at most this
    many px wide (None: kept). ``stride``: only frames 0, stride, 2 stride, ... of
    ``report.frames`` (and their hypotheses) are put in the page; the ranges keep all
    their frames. Raises ValueError, naming the field, for an inconsistent report
    (nothing is written then).
    """
    from .output import atomic_path

    text = render_report(report, max_width=max_width, stride=stride)
    out = Path(path)
    with atomic_path(out) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return out


# ----------------------------------------------------------------------------- stage 1

_FLEXION = dict(zip(FINGERS, FLEXION_NAMES, strict=True))
_UNITS = {"wrist (px)": "px", "palm orientation (deg)": "deg", "finger flexion (deg)": "deg"}
_OVERLAY_NOTES = (
    "Overlay: the input in grey, the model's outline at the smoothed best path's pose in "
    "light blue, its 21 keypoints in red (the true keypoints in green when the input has a "
    "truth.json). Ranges: the spread (min to max) of the beam's hypotheses per frame; "
    "the line is the smoothed best path (its poses averaged over neighbouring frames, so "
    "it may leave the spread); finger flexion is the sum of the finger's three "
    "flexion angles. Table: the frame's beam in the tracker's order (# 0 is the frame's "
    "best, the per-frame best of the metrics; the beam tree draws the same order); pose "
    "'polished' is a pose fitted to the silhouette after the search (beyond the thesis), "
    "whose part scores are those of the pose the search found and which shares that "
    "pose's posterior with it where both are kept; parent: the hypothesis it continues, "
    "# @ frame. Part scores (thesis sec. 2.6), in palm lengths: x_p the palm's mean "
    "overhang length (eq. 2.5); x_ft[i] and x_fa[i] finger i's distance to its matched "
    "protrusion's end and axis (eq. 2.6-2.7; i = 0 thumb .. 4 little); x_o[i] the mean "
    "overhang length of a "
    "finger without a protrusion (sec. 2.6.3); x_h and x_u the whole hand's mean "
    "overhang and underhang lengths (beyond the thesis). d_rough and d_polished: the "
    "pixel disagreement (px², model outside the silhouette plus silhouette left "
    "uncovered) before and after the polish."
)


def _key_values(hyp: Mapping[str, Any]) -> dict[tuple[str, str], float]:
    """(group, name) -> value of the report's key quantities of one poses.json
    hypothesis: wrist (px), palm angles and finger flexions (degrees)."""
    palm, ang = hyp["palm"], hyp["angles_deg"]
    out = {("wrist (px)", f"wrist {c}"): float(palm[f"wrist_{c}"]) for c in ("u", "v")}
    for name in ("phi", "psi", "chi"):
        out[("palm orientation (deg)", name)] = float(palm[name])
    for finger, names in _FLEXION.items():
        out[("finger flexion (deg)", finger)] = float(sum(float(ang[n]) for n in names))
    return out


def _truth_values(pose: ArrayLike, angle_names: Sequence[str]) -> dict[tuple[str, str], float]:
    """The same quantities of a true (25,) pose (px, radians)."""
    p = np.asarray(pose, dtype=np.float64)
    ang = {n: math.degrees(float(a)) for n, a in zip(angle_names, p[5:], strict=True)}
    palm = {"wrist_u": p[0], "wrist_v": p[1]}
    palm |= {k: math.degrees(float(v)) for k, v in zip(("phi", "psi", "chi"), p[2:5], strict=True)}
    return _key_values({"palm": palm, "angles_deg": ang})


def _decode_video(path: Path, wanted: set[int]) -> dict[int, NDArray[np.uint8]]:
    """Frames ``wanted`` of a video as (H, W, 3) uint8."""
    import imageio_ffmpeg

    out: dict[int, NDArray[np.uint8]] = {}
    gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        meta = next(gen)
        w, h = meta["size"]
        for k, buf in enumerate(gen):
            if k in wanted:
                out[k] = np.frombuffer(buf, np.uint8).reshape(h, w, 3).copy()
            if k >= max(wanted, default=-1):
                break
    finally:
        gen.close()
    return out


def _load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot read: {err}") from None


def report_from_track(
    source: str | os.PathLike[str] | Mapping[str, Any],
    *,
    overlays: Mapping[int, NDArray[np.uint8] | bytes] | None = None,
    metrics: Mapping[str, Any] | None = None,
    truth: Mapping[str, Any] | None = None,
    beam_tree: bytes | str | os.PathLike[str] | None = None,
    figures: Mapping[str, bytes | str | os.PathLike[str]] | None = None,
    stride: int | None = None,
    title: str | None = None,
) -> Report:
    """The :class:`Report` of a stage-1 run (``artipose track``).

    ``source``: the run's output folder, or the content of its ``poses.json``
    (:func:`artipose.track.poses_json`). From a folder, whatever is not given is read from
    it: ``poses.json``, ``metrics.json``, ``beam_tree.png``, ``errors.png`` (as a figure),
    the overlays decoded from ``overlay.mp4``, and the truth from the ``truth.json``
    beside the run's input when it is still there.

    ``overlays``: frame index to overlay ((H, W, 3) uint8 or PNG bytes); the report's
    frames are the tracked frames with an overlay, every ``stride``-th (default
    :func:`report_stride`: at most :data:`MAX_REPORT_FRAMES`). ``metrics``: the run's
    ``metrics.json``, ``truth``: :func:`artipose.handsim.load_truth` of its input (both
    optional). ``beam_tree``, ``figures``: PNGs for the page. ``title``: default the
    input's name.

    The page: a summary of the run (statuses, speed, errors against the truth); per
    frame a caption (name, status, note, hypotheses, error against the truth) and one
    row per beam hypothesis (its place in the beam, found or polished, posterior,
    parent, whether on the smoothed path,
    palm angles in degrees, part scores of :mod:`artipose.rough`); ranges of the wrist
    (px), the palm's phi, psi, chi and each finger's flexion (sum of its three flexion
    angles, degrees): min to max over the beam, the smoothed path as the estimate and
    the truth when known.
    """
    folder: Path | None = None
    if isinstance(source, Mapping):
        poses = source
    else:
        folder = Path(source)
        poses = _load_json(folder / "poses.json")
        if metrics is None and (folder / "metrics.json").is_file():
            metrics = _load_json(folder / "metrics.json")
        if beam_tree is None and (folder / "beam_tree.png").is_file():
            beam_tree = folder / "beam_tree.png"
        if figures is None:
            named = {
                "Fit to the silhouette per frame (no truth needed)": "fit.png",
                "Keypoint error per frame": "errors.png",
            }
            figures = {k: folder / v for k, v in named.items() if (folder / v).is_file()}
        if truth is None and poses.get("input"):
            from .frames import truth_path
            from .handsim import load_truth
            from .modelfile import InputError

            tpath = truth_path(poses["input"])
            try:
                truth = load_truth(tpath) if tpath is not None else None
            except InputError:
                truth = None
    try:
        track_frames = list(poses["frames"])
        angle_names = list(poses["angle_names"])
    except (KeyError, TypeError):
        raise ValueError("poses: not the content of a poses.json (no 'frames')") from None
    n = len(track_frames)
    if n == 0:
        raise ValueError("poses: no frames")
    step = report_stride(n) if stride is None else stride
    if not isinstance(step, int) or step < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    wanted = list(range(0, n, step))
    if overlays is None:
        if folder is None or not (folder / "overlay.mp4").is_file():
            raise ValueError("overlays: not given and no overlay.mp4 to read them from")
        overlays = _decode_video(folder / "overlay.mp4", set(wanted))
    shown = [k for k in wanted if k in overlays]
    if not shown:
        raise ValueError("overlays: none of the frames to show has an overlay")

    shape = poses.get("shape") or {}
    truth_frames = list(truth["frames"]) if truth is not None else []
    palm_length = float(truth["palm_length"]) if truth is not None else None

    # ranges: spread over the beam, smoothed path, truth; NaN for a frame without any
    keys = list(_truth_values(np.zeros(5 + len(angle_names)), angle_names))
    lower: dict[tuple[str, str], list[float]] = {key: [] for key in keys}
    upper: dict[tuple[str, str], list[float]] = {key: [] for key in keys}
    est: dict[tuple[str, str], list[float]] = {key: [] for key in keys}
    true: dict[tuple[str, str], list[float]] = {key: [] for key in keys}
    smoothed = poses.get("smoothed_path") or []
    for k, fr in enumerate(track_frames):
        vals = [_key_values(h) for h in fr["hypotheses"]]
        best = fr.get("best", -1)
        path = smoothed[k] if k < len(smoothed) else {}
        if path.get("palm") is not None and 0 <= best < len(vals):
            path_values = _key_values(path)  # the path's own pose (averaged over frames)
        else:
            path_values = vals[best] if 0 <= best < len(vals) else None
        tv = _truth_values(truth_frames[k]["pose"], angle_names) if k < len(truth_frames) else {}
        for key in keys:
            xs = [v[key] for v in vals]
            lower[key].append(min(xs) if xs else math.nan)
            upper[key].append(max(xs) if xs else math.nan)
            est[key].append(path_values[key] if path_values is not None else math.nan)
            true[key].append(tv.get(key, math.nan))
    index = np.arange(n)
    ranges = [
        RangeSeries(
            name=name,
            frames=index,
            lower=lower[(group, name)],
            upper=upper[(group, name)],
            estimate=est[(group, name)],
            truth=true[(group, name)] if truth is not None else None,
            unit=_UNITS[group],
            group=group,
        )
        for group, name in keys
    ]

    # frames, captions, hypotheses
    report_frames: list[ReportFrame] = []
    hypotheses: list[list[dict[str, Value]]] = []
    for k in shown:
        fr = track_frames[k]
        hyps = fr["hypotheses"]
        best = fr.get("best", -1)
        line = f"{fr.get('name', f'frame {k}')}: {fr['status']}"
        if fr.get("note") and fr["note"] != fr["status"]:
            line += f" ({fr['note']})"
        if fr.get("remarks"):
            line += f" [{'; '.join(fr['remarks'])}]"
        more = f"{len(hyps)} hypotheses, {fr.get('candidates', 0)} candidates"
        more += f", {float(fr.get('seconds', 0.0)):.2f} s"
        if palm_length and k < len(truth_frames) and k < len(smoothed):
            kp = smoothed[k].get("keypoints")
            if kp is not None:
                err = np.linalg.norm(
                    np.asarray(kp, float) - np.asarray(truth_frames[k]["keypoints_2d"], float),
                    axis=1,
                ).mean()
                more += f"; keypoint error {err / palm_length:.3f} palm lengths"
            else:
                more += "; no estimate"
        report_frames.append(ReportFrame(k, overlays[k], f"{line}\n{more}"))
        rows: list[dict[str, Value]] = []
        for i, h in enumerate(hyps):
            parent = h.get("parent")
            row: dict[str, Value] = {
                "#": i,
                "pose": "polished" if "found_pose" in h else "found",
                "posterior": h["posterior"],
                "parent (# @ frame)": (
                    None if parent is None else f"{parent} @ {h.get('parent_frame')}"
                ),
                "on path": i == best,
                "phi (deg)": h["palm"]["phi"],
                "psi (deg)": h["palm"]["psi"],
                "chi (deg)": h["palm"]["chi"],
            }
            row |= {str(name): v for name, v in h.get("scores", {}).items()}
            rows.append(row)
        hypotheses.append(rows)

    # summary
    statuses: dict[str, int] = {}
    for fr in track_frames:
        statuses[fr["status"]] = statuses.get(fr["status"], 0) + 1
    summary: dict[str, Any] = {
        "input": poses.get("input"),
        "frames": n,
        "statuses": statuses,
        "beam": poses.get("beam"),
        "hand": poses.get("side"),
        "palm length (px)": shape.get("palm_length"),
        "seconds per frame (tracking only)": float(
            np.mean([float(f.get("seconds", 0.0)) for f in track_frames])
        ),
        "candidates per frame": float(np.mean([f.get("candidates", 0) for f in track_frames])),
        "hypotheses per frame": float(np.mean([len(f["hypotheses"]) for f in track_frames])),
    }
    if metrics is not None:
        for path_key, label in (("smoothed", "smoothed path"), ("per_frame", "per-frame best")):
            m = metrics.get(path_key) or {}
            summary[f"{label}: keypoint error (palm lengths)"] = m.get("mean_keypoint_error_rel")
            summary[f"{label}: keypoint error (px)"] = m.get("mean_keypoint_error_px")
            summary[f"{label}: joint angle error (deg)"] = m.get("mean_joint_angle_error_deg")
            summary[f"{label}: palm orientation error (deg)"] = m.get("palm_orientation_error_deg")
            summary[f"{label}: lost frames"] = m.get("lost_frames")
    summary["frames shown"] = f"{len(shown)}" + (f" (one in {step})" if step > 1 else "")

    if title is None:
        name = Path(str(poses.get("input") or "")).name
        title = f"artipose track: {name}" if name else "artipose track"
    return Report(
        title=title,
        frames=report_frames,
        summary=summary,
        notes=_OVERLAY_NOTES,
        ranges=ranges,
        hypotheses=hypotheses,
        beam_tree=beam_tree,
        figures=dict(figures or {}),
    )
