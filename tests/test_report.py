"""report.html (artipose.report): the page's structure, embedded data and images, no
external URL, atomic writing and bad input, the stage-1 report of ``artipose track``, and
the page in headless Chromium (skipped where no Chromium is installed)."""

from __future__ import annotations

import base64
import io
import json
import math
import os
import shutil
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from artipose.handsim import make_hand_sequence, write_sequence
from artipose.report import (
    RangeSeries,
    Report,
    ReportFrame,
    png_bytes,
    render_report,
    report_from_track,
    report_stride,
    write_report,
)
from artipose.track import run_track

SVG_NAMESPACE = "http://www.w3.org/2000/svg"


class Page(HTMLParser):
    """Every start tag with its attributes, and the text of every <script>."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.scripts: list[tuple[dict[str, str | None], str]] = []
        self._script: dict[str, str | None] | None = None
        self._text: list[str] = []
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag == "script":
            self._script, self._text = dict(attrs), []

    def handle_endtag(self, tag):
        if tag == "script" and self._script is not None:
            self.scripts.append((self._script, "".join(self._text)))
            self._script = None

    def handle_data(self, data):
        if self._script is not None:
            self._text.append(data)

    def by_id(self, ident: str) -> tuple[str, dict[str, str | None]]:
        found = [t for t in self.tags if t[1].get("id") == ident]
        assert len(found) == 1, f"{len(found)} elements with id {ident!r}"
        return found[0]

    def data(self) -> dict:
        found = [s for a, s in self.scripts if a.get("id") == "report-data"]
        assert len(found) == 1
        return json.loads(found[0])


def decode_png(uri: str) -> np.ndarray:
    prefix = "data:image/png;base64,"
    assert uri.startswith(prefix)
    with Image.open(io.BytesIO(base64.b64decode(uri[len(prefix) :]))) as im:
        return np.asarray(im.convert("RGB"))


def nan_array(rows) -> np.ndarray:
    """A JSON list (of lists) with None as NaN."""
    return np.array(
        [[math.nan if v is None else v for v in r] if isinstance(r, list) else r for r in rows],
        dtype=np.float64,
    )


def overlay(seed: int, h: int = 60, w: int = 80) -> np.ndarray:
    """An overlay-like RGB image: grey background and a few coloured pixels."""
    rng = np.random.default_rng(seed)
    img = np.repeat(rng.integers(0, 2, (h, w), dtype=np.uint8)[:, :, None] * 255, 3, axis=2)
    img[rng.integers(0, h, 20), rng.integers(0, w, 20)] = (255, 60, 30)
    img[seed % h, :] = (0, 190, 255)
    return img


def png_of(img: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def sample_report(n: int = 6) -> Report:
    """n frames (numbered 10, 12, ...), three series (one with two regions and gaps)."""
    frames = []
    for j in range(n):
        img: np.ndarray | bytes = overlay(j)
        if j % 3 == 1:
            img = overlay(j)[:, :, 0].copy()  # grey
        elif j % 3 == 2:
            img = png_of(overlay(j))
        frames.append(ReportFrame(10 + 2 * j, img, f"frame {10 + 2 * j}: status {j}"))
    t = np.arange(10, 10 + 2 * n, 2)
    lo = np.linspace(0.0, 1.0, n)
    two_lo = np.stack([lo, lo + 2.0], axis=1)
    two_lo[1, 1] = np.nan  # region 2 missing at one frame
    ranges = [
        RangeSeries("length 1", t, 20 + lo, 25 + lo, truth=22 + lo, unit="px", group="lengths"),
        RangeSeries(
            "angle 1",
            t,
            np.where(t == 14, np.nan, -lo),
            np.where(t == 14, np.nan, lo),
            estimate=0.1 * lo,
            unit="deg",
            group="angles (deg)",
        ),
        RangeSeries("angle 2", t, two_lo, two_lo + 0.5, unit="deg", group="angles (deg)"),
    ]
    hyps = [
        [
            {"rank": i, "posterior": 1.0 / (i + 1), "region": f"r{i}", "best": i == 0}
            for i in range(j % 3 + 1)
        ]
        for j in range(n)
    ]
    return Report(
        title="test <report> & </script>",
        frames=frames,
        summary={"frames": n, "error": 0.123456, "statuses": {"ok": n}, "missing": None},
        notes="colours: red = estimate",
        ranges=ranges,
        hypotheses=hyps,
        beam_tree=png_of(overlay(99, 40, 120)),
        figures={"errors": png_of(overlay(98, 30, 50))},
    )


@pytest.fixture(scope="module")
def sample() -> Report:
    return sample_report()


@pytest.fixture(scope="module")
def sample_html(sample, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("report") / "report.html"
    assert write_report(path, sample) == path
    return path


# ------------------------------------------------------------------------- the page


def test_page_has_the_slider_images_and_tables(sample, sample_html):
    text = sample_html.read_text(encoding="utf-8")
    page = Page(text)
    assert text.startswith("<!DOCTYPE html>")
    tag, slider = page.by_id("frame")
    assert tag == "input" and slider["type"] == "range"
    assert (slider["min"], slider["max"], slider["value"]) == (
        "0",
        str(len(sample.frames) - 1),
        "0",
    )
    for ident in ("prev", "next", "caption", "frame-number", "hypotheses-table", "range-charts"):
        page.by_id(ident)
    # the first overlay is the <img>'s source, pixel for pixel (palette PNGs are lossless)
    _, img = page.by_id("overlay")
    assert np.array_equal(decode_png(img["src"]), sample.frames[0].image)
    # the title is escaped: one <title>, two scripts, no stray tag from the text
    assert "test &lt;report&gt; &amp; &lt;/script&gt;" in text
    assert [t for t, _ in page.tags].count("script") == 2
    assert not any(t == "report" for t, _ in page.tags)
    # summary: one header cell an item, formatted
    summary_text = text[text.index('<div id="summary">') : text.index("</header>")]
    assert summary_text.count("<th>") == len(sample.summary)
    assert "0.1235" in summary_text and "ok: 6" in summary_text and "\u2014" in summary_text
    # beam tree and figure embedded
    srcs = [a["src"] for t, a in page.tags if t == "img"]
    assert len(srcs) == 3
    assert decode_png(srcs[1]).shape == (40, 120, 3) and decode_png(srcs[2]).shape == (30, 50, 3)


def test_embedded_data_matches_the_report(sample, sample_html):
    data = Page(sample_html.read_text(encoding="utf-8")).data()
    assert data["title"] == sample.title
    assert [f["index"] for f in data["frames"]] == [f.index for f in sample.frames]
    assert [f["caption"] for f in data["frames"]] == [f.caption for f in sample.frames]
    for f, given in zip(data["frames"], sample.frames, strict=True):
        want = given.image
        if isinstance(want, bytes):
            want = np.asarray(Image.open(io.BytesIO(want)).convert("RGB"))
        elif want.ndim == 2:
            want = np.repeat(want[:, :, None], 3, axis=2)
        assert np.array_equal(decode_png(f["src"]), want)
    assert len(data["ranges"]) == len(sample.ranges)
    for got, s in zip(data["ranges"], sample.ranges, strict=True):
        assert (got["name"], got["unit"], got["group"]) == (s.name, s.unit, s.group)
        assert got["frames"] == [int(v) for v in s.frames]
        lower, upper = np.asarray(s.lower, float), np.asarray(s.upper, float)
        regions = 1 if lower.ndim == 1 else lower.shape[1]
        assert got["regions"] == regions
        np.testing.assert_array_equal(nan_array(got["lower"]), lower.reshape(len(lower), -1))
        np.testing.assert_array_equal(nan_array(got["upper"]), upper.reshape(len(upper), -1))
        for key in ("truth", "estimate"):
            want = getattr(s, key)
            if want is None:
                assert got[key] is None
            else:
                np.testing.assert_array_equal(nan_array(got[key]), np.asarray(want, float))
    assert data["hypotheses"] == [list(rows) for rows in sample.hypotheses]


def test_no_external_urls(sample_html):
    text = sample_html.read_text(encoding="utf-8")
    page = Page(text)
    for tag, attrs in page.tags:
        for name in ("src", "href", "srcset", "action", "poster", "data"):
            value = attrs.get(name)
            if value is not None:
                assert "http" not in value.lower(), (tag, name, value[:80])
                assert value.startswith(("data:image/png;base64,", "#")), (tag, name, value[:80])
    assert not any(t in ("link", "iframe", "object", "embed", "base") for t, _ in page.tags)
    assert all("src" not in a for a, _ in page.scripts)
    # the only "://" is the SVG namespace the script creates elements in (a name, not a fetch)
    assert text.replace(SVG_NAMESPACE, "").count("://") == 0
    assert "url(" not in text and "@import" not in text


def test_stride_keeps_every_kth_frame_and_all_range_frames(tmp_path):
    rep = sample_report(10)
    page = Page(render_report(rep, stride=3))
    data = page.data()
    assert [f["index"] for f in data["frames"]] == [10, 16, 22, 28]
    assert data["hypotheses"] == [list(rep.hypotheses[j]) for j in (0, 3, 6, 9)]
    assert all(len(s["frames"]) == 10 for s in data["ranges"])
    assert page.by_id("frame")[1]["max"] == "3"
    assert report_stride(40) == 1 and report_stride(401, 200) == 3


def test_overlays_are_shrunk_to_max_width():
    big = np.zeros((300, 1000, 3), np.uint8)
    big[:, 500:] = 255
    small = Image.open(io.BytesIO(png_bytes(big, max_width=480)))
    assert small.size == (480, 144) and small.mode == "P"
    assert Image.open(io.BytesIO(png_bytes(big, max_width=None))).size == (1000, 300)
    # PNG bytes narrower than max_width pass through unchanged
    raw = png_of(overlay(3))
    assert png_bytes(raw, max_width=480) == raw
    assert Image.open(io.BytesIO(png_bytes(png_of(big), max_width=200))).size == (200, 60)
    # more than 256 colours: quantised, still the right size and close to the input
    rng = np.random.default_rng(0)
    noisy = rng.integers(0, 256, (50, 60, 3), dtype=np.uint8)
    back = np.asarray(Image.open(io.BytesIO(png_bytes(noisy))).convert("RGB"))
    assert back.shape == noisy.shape and np.abs(back.astype(int) - noisy).mean() < 40


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path, sample):
    path = tmp_path / "report.html"
    write_report(path, sample)
    first = path.read_text(encoding="utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]
    bad = Report("bad", [ReportFrame(0, np.zeros((4, 4), np.float64))])
    with pytest.raises(ValueError, match=r"frames\[0\]: image: expected uint8"):
        write_report(path, bad)
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]
    assert path.read_text(encoding="utf-8") == first
    write_report(tmp_path / "sub" / "r.html", sample)  # makes the folder
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["r.html"]


def _series(**kw) -> RangeSeries:
    base = dict(name="a", frames=[0, 1, 2], lower=[0.0, 0.0, 0.0], upper=[1.0, 1.0, 1.0])
    return RangeSeries(**(base | kw))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(frames=[]), r"a report needs at least one frame"),
        (dict(frames=[ReportFrame(0, b"not a png")]), r"frames\[0\]: image: bytes that are not"),
        (dict(frames=[ReportFrame(0, np.zeros((4, 4, 2), np.uint8))]), r"expected shape \(H, W\)"),
        (
            dict(frames=[ReportFrame(1, None), ReportFrame(1, None)]),
            r"frames\[1\]: index 1 after 1",
        ),
        (dict(frames=[ReportFrame(1.5, None)]), r"frames\[0\]: index must be an integer"),
        (dict(hypotheses=[[], []]), r"hypotheses: 2 lists for 1 frames"),
        (dict(hypotheses=[[{"a": [1, 2]}]]), r"hypotheses\[0\]\[0\]\['a'\]: expected a number"),
        (dict(hypotheses=[[(1, 2)]]), r"hypotheses\[0\]\[0\]: expected a mapping"),
        (
            dict(ranges=[_series(lower=[0.0, 2.0, 0.0])]),
            r"ranges\[0\] \('a'\): lower > upper at frame 1",
        ),
        (dict(ranges=[_series(upper=[1.0, 1.0])]), r"lower \(3,\) and upper \(2,\) differ"),
        (dict(ranges=[_series(frames=[0, 2, 1])]), r"frames must strictly increase"),
        (dict(ranges=[_series(frames=[0, 0.5, 1])]), r"frames must be integers"),
        (dict(ranges=[_series(truth=[1.0])]), r"truth must have shape \(3,\)"),
        (dict(ranges=[_series(lower="abc")]), r"lower is not numeric"),
        (dict(ranges=[_series(name="")]), r"ranges\[0\]: name must be a non-empty string"),
        (dict(ranges=[_series(), _series()]), r"'a' twice in group ''"),
        (dict(ranges=[(1, 2)]), r"ranges\[0\]: expected a RangeSeries"),
        (dict(beam_tree=b"GIF89a"), r"beam_tree: not a PNG file"),
        (dict(beam_tree="/nonexistent/tree.png"), r"beam_tree: cannot read /nonexistent"),
        (dict(summary=[1, 2]), r"summary: expected a mapping"),
    ],
)
def test_bad_input_is_a_clear_value_error(change, message, tmp_path):
    fields = dict(title="t", frames=[ReportFrame(0, np.zeros((4, 4), np.uint8))]) | change
    with pytest.raises(ValueError, match=message):
        write_report(tmp_path / "report.html", Report(**fields))
    assert list(tmp_path.iterdir()) == []


def test_bad_stride_and_report_type(sample, tmp_path):
    with pytest.raises(ValueError, match=r"stride must be an integer >= 1"):
        write_report(tmp_path / "r.html", sample, stride=0)
    with pytest.raises(ValueError, match=r"report: expected a Report"):
        write_report(tmp_path / "r.html", {"title": "x"})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"max_width must be >= 1"):
        png_bytes(overlay(0), max_width=0)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------- stage 1


@pytest.fixture(scope="module")
def track_run(tmp_path_factory) -> Path:
    """``run_track`` on 4 simulated frames (beam 3), with truth.json beside the input."""
    seq = make_hand_sequence("finger-bend", 0, frames=4)
    src = tmp_path_factory.mktemp("sim")
    write_sequence(seq, src, progress=False)
    out = tmp_path_factory.mktemp("track") / "out"
    report = run_track(src, out, beam=3, progress=False)
    assert "report.html" in report.written
    return out


def test_track_writes_the_report(track_run):
    poses = json.loads((track_run / "poses.json").read_text())
    page = Page((track_run / "report.html").read_text(encoding="utf-8"))
    data = page.data()
    frames = poses["frames"]
    assert [f["index"] for f in data["frames"]] == list(range(len(frames)))
    assert all(f["src"].startswith("data:image/png;base64,") for f in data["frames"])
    assert decode_png(data["frames"][0]["src"]).shape == (240, 320, 3)
    for f, fr in zip(data["frames"], frames, strict=True):
        assert f["caption"].startswith(f"{fr['name']}: {fr['status']}")
        assert "palm lengths" in f["caption"]  # the error against the truth
    # the hypotheses table: one row per beam hypothesis, posteriors and scores as written
    for rows, fr in zip(data["hypotheses"], frames, strict=True):
        assert [r["posterior"] for r in rows] == [h["posterior"] for h in fr["hypotheses"]]
        assert [r["on path"] for r in rows] == [i == fr["best"] for i in range(len(rows))]
        for r, h in zip(rows, fr["hypotheses"], strict=True):
            assert r["phi (deg)"] == h["palm"]["phi"]
            assert all(r[k] == v for k, v in h["scores"].items())
    # the ranges: min and max over the beam, the smoothed path, the truth
    series = {s["name"]: s for s in data["ranges"]}
    assert {"wrist u", "wrist v", "phi", "psi", "chi", "thumb", "index", "little"} <= set(series)
    psi, index = series["psi"], series["index"]
    assert psi["group"] == "palm orientation (deg)" and psi["unit"] == "deg"
    for k, fr in enumerate(frames):
        vals = [h["palm"]["psi"] for h in fr["hypotheses"]]
        assert psi["lower"][k] == [pytest.approx(min(vals))]
        assert psi["upper"][k] == [pytest.approx(max(vals))]
        # the estimate is the smoothed path's pose (averaged over neighbouring frames)
        assert psi["estimate"][k] == pytest.approx(poses["smoothed_path"][k]["palm"]["psi"])
        flex = [
            sum(h["angles_deg"][f"index_{j}"] for j in ("mcp_flex", "pip", "dip"))
            for h in fr["hypotheses"]
        ]
        assert index["lower"][k] == [pytest.approx(min(flex))]
        assert index["upper"][k] == [pytest.approx(max(flex))]
    truth = json.loads((Path(poses["input"]) / "truth.json").read_text())
    true_psi = [math.degrees(f["pose"][3]) for f in truth["frames"]]
    assert psi["truth"] == pytest.approx(true_psi)
    text = (track_run / "report.html").read_text(encoding="utf-8")
    assert "Beam tree" in text and "Keypoint error per frame" in text


def test_report_from_the_track_folder(track_run, tmp_path):
    """From the folder alone: the overlays decoded from overlay.mp4, every second frame."""
    rep = report_from_track(track_run, stride=2)
    assert [f.index for f in rep.frames] == [0, 2]
    assert all(f.image.shape == (240, 320, 3) for f in rep.frames)
    assert len(rep.hypotheses) == 2 and rep.beam_tree is not None
    assert rep.summary["frames"] == 4 and rep.summary["smoothed path: lost frames"] == 0
    path = write_report(tmp_path / "r.html", rep)
    assert Page(path.read_text(encoding="utf-8")).by_id("frame")[1]["max"] == "1"
    with pytest.raises(ValueError, match="not the content of a poses.json"):
        report_from_track({"x": 1}, overlays={})
    with pytest.raises(ValueError, match="overlays: not given and no overlay.mp4"):
        report_from_track(json.loads((track_run / "poses.json").read_text()))


# ------------------------------------------------------------------------- in Chromium


def _find(name: str) -> str | None:
    found = shutil.which(name)
    if found is None and os.path.exists(f"/usr/bin/{name}"):
        found = f"/usr/bin/{name}"
    return found


CHROMIUM = _find("chromium")
CHROMEDRIVER = _find("chromedriver")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
)

# Runs before the page's own scripts: keeps every error and console.error for the test.
CAPTURE = """
window.__errors = [];
window.addEventListener('error', function (e) { window.__errors.push('error: ' + e.message); });
window.addEventListener('unhandledrejection', function (e) {
  window.__errors.push('rejection: ' + e.reason); });
var _error = console.error;
console.error = function () {
  window.__errors.push('console.error: ' + Array.prototype.join.call(arguments, ' '));
  return _error.apply(console, arguments);
};
"""


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("no Chromium installed (apt-get install chromium chromium-driver)")
    if CHROMEDRIVER is None:
        pytest.skip("no chromedriver installed (apt-get install chromium-driver)")
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium not installed (pip install '.[test]')"
    )
    from selenium.webdriver.chrome.service import Service

    os.environ.setdefault("SE_OFFLINE", "true")  # never let Selenium fetch a driver
    profile = tempfile.mkdtemp(prefix="artipose-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": CAPTURE})
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def load(driver, path: Path) -> None:
    """Open ``path`` via file:// and fail on any console error or page error."""
    driver.get(path.resolve().as_uri())
    assert driver.execute_script("return document.readyState") == "complete"
    assert driver.execute_script("return window.reportReady === true")
    logs = driver.get_log("browser")
    assert [e for e in logs if e["level"] in ("SEVERE", "ERROR")] == []
    assert driver.execute_script("return window.__errors") == []
    resources = driver.execute_script(
        "return performance.getEntriesByType('resource').map(function (e) { return e.name; })"
    )
    assert [r for r in resources if not r.startswith("data:")] == []


def state(driver) -> dict:
    return driver.execute_script(
        """
        var img = document.getElementById('overlay');
        return {
          slider: document.getElementById('frame').value,
          number: document.getElementById('frame-number').textContent,
          caption: document.getElementById('caption').textContent,
          src: img.getAttribute('src'),
          width: img.naturalWidth,
          rows: document.querySelectorAll('#hypotheses-table tbody tr:not(.head)').length,
          markers: Array.prototype.map.call(document.querySelectorAll('line.marker'),
            function (m) { return parseFloat(m.getAttribute('x1')); }),
          charts: document.querySelectorAll('.chart svg').length,
          bands: document.querySelectorAll('.chart polygon.band').length
        };
        """
    )


def test_page_in_chromium_loads_and_the_slider_moves(browser, sample, sample_html):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    load(browser, sample_html)
    data = Page(sample_html.read_text(encoding="utf-8")).data()
    s0 = state(browser)
    assert s0["slider"] == "0" and s0["number"] == "10"
    assert s0["src"] == data["frames"][0]["src"] and s0["width"] == 80
    assert s0["caption"] == sample.frames[0].caption
    assert s0["charts"] == len(sample.ranges) == len(s0["markers"])
    # series 2 has a gap (2 bands), series 3 two regions, one with a gap (3 bands)
    assert s0["bands"] == 1 + 2 + 3
    assert s0["rows"] == len(sample.hypotheses[0])

    browser.find_element(By.TAG_NAME, "body").send_keys(Keys.ARROW_RIGHT)
    s1 = state(browser)
    assert s1["slider"] == "1" and s1["number"] == "12"
    assert s1["src"] == data["frames"][1]["src"] != s0["src"]
    assert s1["caption"] == sample.frames[1].caption
    assert s1["rows"] == len(sample.hypotheses[1])
    assert all(b > a for a, b in zip(s0["markers"], s1["markers"], strict=True))

    browser.execute_script(
        "var s = document.getElementById('frame'); s.value = '4';"
        "s.dispatchEvent(new Event('input', {bubbles: true}));"
    )
    s4 = state(browser)
    assert s4["number"] == "18" and s4["src"] == data["frames"][4]["src"]
    assert s4["rows"] == len(sample.hypotheses[4])
    assert all(b > a for a, b in zip(s1["markers"], s4["markers"], strict=True))

    browser.find_element(By.TAG_NAME, "body").send_keys(Keys.END)
    assert state(browser)["number"] == str(sample.frames[-1].index)
    browser.find_element(By.ID, "prev").click()
    assert state(browser)["number"] == str(sample.frames[-2].index)
    browser.find_element(By.TAG_NAME, "body").send_keys(Keys.HOME)
    back = state(browser)
    assert back["number"] == "10" and back["markers"] == s0["markers"]
    assert browser.find_element(By.ID, "frame").get_attribute("aria-valuetext") == "frame 10"
    # the arrows in the focused hypotheses table scroll it and leave the frame alone
    browser.find_element(By.CSS_SELECTOR, "div.scroll").send_keys(Keys.ARROW_RIGHT)
    assert state(browser)["number"] == "10"
    assert browser.execute_script("return window.__errors") == []
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []


def test_stage1_report_in_chromium(browser, track_run, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    load(browser, track_run / "report.html")
    s0 = state(browser)
    assert s0["number"] == "0" and s0["width"] == 320 and s0["charts"] >= 10
    browser.find_element(By.ID, "frame").send_keys(Keys.ARROW_RIGHT)  # the slider's own keys
    s1 = state(browser)
    assert s1["number"] == "1" and s1["src"] != s0["src"]
    assert all(b > a for a, b in zip(s0["markers"], s1["markers"], strict=True))
    shot = tmp_path / "report.png"
    assert browser.save_screenshot(str(shot))
    pixels = np.asarray(Image.open(shot).convert("L"))
    assert pixels.std() > 10  # not a blank page
    assert browser.execute_script("return window.__errors") == []


def test_frames_without_image_and_chart_clicks_in_chromium(browser, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    t = np.arange(20)
    rep = Report(
        "no images",
        [ReportFrame(0, overlay(0)), ReportFrame(5, None, "lost"), ReportFrame(15, overlay(1))],
        ranges=[RangeSeries("a", t, np.where(t == 7, np.nan, t), t + 1.0, unit="px")],
    )
    path = write_report(tmp_path / "r.html", rep)
    load(browser, path)
    body = browser.find_element(By.TAG_NAME, "body")
    body.send_keys(Keys.ARROW_RIGHT)
    shown = browser.execute_script(
        "return [document.getElementById('overlay').style.display,"
        " getComputedStyle(document.getElementById('no-image')).display,"
        " document.getElementById('caption').textContent]"
    )
    assert shown == ["none", "block", "lost"]
    # a click near the right end of the chart shows the last frame
    chart = browser.find_element(By.CSS_SELECTOR, ".chart")
    browser.execute_script(
        "var r = arguments[0].getBoundingClientRect();"
        "arguments[0].dispatchEvent(new MouseEvent('click', {clientX: r.right - 5,"
        " clientY: r.top + r.height / 2, bubbles: true}));",
        chart,
    )
    assert state(browser)["number"] == "15"
    assert browser.execute_script("return window.__errors") == []


def test_charts_with_a_flat_or_tiny_span_and_grouped_rows_in_chromium(browser, tmp_path):
    """A series whose values differ by less than the floats' spacing (the value grid
    finds no step) and an all-zero one draw with the others; hypotheses rows with other
    columns get their own header row, which is not counted as a hypothesis."""
    t = np.arange(6)
    rep = Report(
        "flat",
        [ReportFrame(int(k), overlay(int(k))) for k in t],
        ranges=[
            RangeSeries("tiny", t, np.full(6, 160.0), np.full(6, 160.00000000000003), unit="px"),
            RangeSeries("zero", t, np.zeros(6), np.zeros(6), unit="px"),
            RangeSeries("plain", t, t * 1.0, t + 2.0, unit="px"),
        ],
        hypotheses=[
            [{"#": 0, "posterior": 0.7, "x_p": 0.1}, {"#": 1, "posterior": 0.3, "x_p": 0.2}]
            + [{"#": "stage 2: index", "regions": 1, "observation": "base only"}]
            for _ in t
        ],
    )
    path = write_report(tmp_path / "r.html", rep)
    load(browser, path)
    assert browser.execute_script("return window.__errors") == []
    assert state(browser)["charts"] == 3 and state(browser)["rows"] == 3
    heads = browser.execute_script(
        "return Array.prototype.map.call(document.querySelectorAll("
        "'#hypotheses-table tr.head th'), function (th) { return th.textContent; })"
    )
    assert heads == ["#", "regions", "observation"]
