"""Reading ``artipose track`` input (artipose.frames) and the tracker's figures
(artipose.trackviz)."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest
from skimage.segmentation import find_boundaries

from artipose.frames import (
    Frame,
    count_frames,
    list_inputs,
    read_frames,
    segment,
    truth_path,
)
from artipose.modelfile import InputError
from artipose.trackviz import (
    MEDIAPIPE_CONNECTIONS,
    MODEL_COLOUR,
    TREE_ROW,
    overlay_image,
    plot_beam_tree,
    write_overlay_strip,
    write_overlay_video,
)

PNG = b"\x89PNG\r\n\x1a\n"


def disk(shape: tuple[int, int], centre: tuple[float, float], radius: float) -> np.ndarray:
    """(H, W) bool disk, centre (row, col)."""
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    return (yy - centre[0]) ** 2 + (xx - centre[1]) ** 2 <= radius**2


def hidden(folder: Path) -> list[str]:
    """Names of leftover temporary files (atomic_path makes '.STEM.xxxx.SUFFIX')."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# ----------------------------------------------------------------------------- inputs


def test_natural_order_and_other_files_ignored(tmp_path: Path) -> None:
    img = np.zeros((4, 5), np.uint8)
    for name in ["frame10.png", "frame2.png", "Frame1.png", "frame2b.jpg", "frame010b.bmp"]:
        iio.imwrite(tmp_path / name, img)
    (tmp_path / "truth.json").write_text("{}")
    (tmp_path / "notes.txt").write_text("not an image")
    iio.imwrite(tmp_path / ".frame0.png", img)  # a temporary file of an atomic write
    (tmp_path / "sub.png").mkdir()
    kind, paths = list_inputs(tmp_path)
    assert kind == "folder"
    assert [p.name for p in paths] == [
        "Frame1.png",
        "frame2.png",
        "frame2b.jpg",
        "frame10.png",
        "frame010b.bmp",
    ]
    assert count_frames(tmp_path) == 5


def test_binary_pngs_give_the_written_masks(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    masks = [rng.random((30, 40)) < p for p in (0.1, 0.5, 0.9)]
    for i, m in enumerate(masks):
        # 0/255, 0/1 and a colour image with two colours (dark red hand on dark blue)
        if i == 0:
            arr = m.astype(np.uint8) * 255
        elif i == 1:
            arr = m.astype(np.uint8)
        else:
            arr = np.where(m[:, :, None], [200, 30, 30], [0, 0, 90]).astype(np.uint8)
        iio.imwrite(tmp_path / f"{i:04d}.png", arr)
    (tmp_path / "truth.json").write_text("{}")
    frames = list(read_frames(tmp_path))
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.name for f in frames] == ["0000.png", "0001.png", "0002.png"]
    for f, m in zip(frames, masks, strict=True):
        assert f.error is None and f.ok
        assert f.mask is not None and f.mask.dtype == np.bool_
        np.testing.assert_array_equal(f.mask, m)
        assert f.image is not None and f.image.dtype == np.uint8
    assert frames[0].image.shape == (30, 40) and frames[2].image.shape == (30, 40, 3)
    assert truth_path(tmp_path) == tmp_path / "truth.json"


def test_otsu_on_noisy_grey_blob() -> None:
    rng = np.random.default_rng(2)
    blob = disk((120, 160), (60, 70), 30)
    img = np.where(blob, 170.0, 50.0) + rng.normal(0.0, 25.0, blob.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    mask = segment(img)
    assert mask.shape == blob.shape and mask.dtype == np.bool_
    wrong = np.count_nonzero(mask != blob)
    assert wrong < 0.03 * blob.size
    # a colour version of the same picture segments the same way
    rgb = np.repeat(img[:, :, None], 3, axis=2)
    np.testing.assert_array_equal(segment(rgb), mask)
    # as_mask on a grey picture (its levels fill the range: not a lossy mask): any nonzero
    # pixel is hand, so the noisy background is hand too
    assert segment(img, as_mask=True).sum() == np.count_nonzero(img)


def test_a_dark_hand_on_a_light_background_with_dark_hand(tmp_path: Path) -> None:
    """dark_hand takes the darker Otsu class (or the darker of two levels) as the hand:
    the inverted picture gives the mask the bright one gives, through read_frames too;
    a dark uniform image is all hand, a light one none; sensor noise is still no hand."""
    rng = np.random.default_rng(3)
    blob = disk((120, 160), (60, 70), 30)
    bright = np.clip(np.where(blob, 170.0, 50.0) + rng.normal(0.0, 25.0, blob.shape), 0, 255)
    bright = bright.astype(np.uint8)
    inverted = 255 - bright
    np.testing.assert_array_equal(segment(inverted, dark_hand=True), segment(bright))
    assert np.count_nonzero(segment(inverted) != ~segment(bright)) == 0  # the background
    two = np.where(blob, 20, 200).astype(np.uint8)
    np.testing.assert_array_equal(segment(two, dark_hand=True), blob)
    assert segment(np.zeros((5, 6), np.uint8), dark_hand=True).all()
    assert not segment(np.full((5, 6), 255, np.uint8), dark_hand=True).any()
    noise = np.clip(200.0 + rng.normal(0.0, 4.0, (120, 160)), 0, 255).astype(np.uint8)
    assert not segment(noise, dark_hand=True).any()
    holes = inverted / 255.0  # a float image with pixels of no value: background either way
    holes[:5, :5] = np.nan
    filled = segment(holes, dark_hand=True)
    assert not filled[:5, :5].any()  # not taken as the (dark) hand
    assert np.count_nonzero(filled != segment(bright)) < 0.002 * blob.size
    iio.imwrite(tmp_path / "0.png", inverted)
    (f,) = read_frames(tmp_path, dark_hand=True)
    np.testing.assert_array_equal(f.mask, segment(bright))
    assert f.note is None
    (g,) = read_frames(tmp_path)  # the light background taken as hand: named
    assert "(--dark-hand)" in g.note


@pytest.mark.parametrize("sigma", [2.0, 4.0, 8.0])
def test_sensor_noise_on_a_dark_frame_is_no_hand(sigma: float) -> None:
    """A dark frame before the hand comes in: Otsu splits its noise into blobs at a few
    grey levels apart, which is no hand; the same frame with a bright hand in it is."""
    rng = np.random.default_rng(int(sigma))
    dark = np.clip(18.0 + rng.normal(0.0, sigma, (120, 160)), 0, 255).astype(np.uint8)
    assert not segment(dark).any()
    assert not segment(np.repeat(dark[:, :, None], 3, axis=2)).any()
    blob = disk((120, 160), (60, 80), 25)
    lit = np.where(blob, 150, dark).astype(np.uint8)
    assert np.count_nonzero(segment(lit) != blob) < 0.01 * blob.size


def test_a_mask_stored_lossily_is_read_at_half_scale() -> None:
    """A mask through a lossy codec: edge and background values near 0 and 255 (many
    levels); --mask takes the pixels above half of full scale, not every nonzero one."""
    rng = np.random.default_rng(4)
    blob = disk((90, 120), (45, 60), 20)
    noisy = np.where(blob, 255 - rng.integers(0, 20, blob.shape), rng.integers(0, 20, blob.shape))
    noisy = noisy.astype(np.uint8)
    assert len(np.unique(noisy)) > 16
    np.testing.assert_array_equal(segment(noisy, as_mask=True), blob)
    np.testing.assert_array_equal(segment(blob.astype(np.uint8), as_mask=True), blob)  # 0/1


def test_a_part_label_image_and_deep_frames_keep_their_hand() -> None:
    """17 values (the 16 parts of the hand model and the background) are a label image,
    not a lossy mask; a 12-bit camera's frames in uint16 keep their contrast."""
    labels = np.zeros((40, 50), np.uint8)
    for k in range(1, 17):
        labels[2 * k : 2 * k + 2, 5:45] = k
    np.testing.assert_array_equal(segment(labels, as_mask=True), labels != 0)
    blob = disk((60, 80), (30, 40), 15)
    rng = np.random.default_rng(3)
    deep = np.where(blob, 4000.0, 100.0) + rng.normal(0.0, 30.0, blob.shape)
    deep = np.clip(deep, 0, 4095).astype(np.uint16)
    assert np.count_nonzero(segment(deep) != blob) < 0.01 * blob.size
    dark = np.clip(100.0 + rng.normal(0.0, 30.0, blob.shape), 0, 4095).astype(np.uint16)
    assert not segment(dark).any()  # the same sensor's noise alone: no hand


def test_a_folder_of_images_of_two_sizes_is_refused(tmp_path: Path) -> None:
    """A frame of another size (a second camera, a thumbnail left in the folder) is named
    before anything is read."""
    for k in range(3):
        iio.imwrite(tmp_path / f"{k:04d}.png", np.zeros((24, 32), np.uint8))
    iio.imwrite(tmp_path / "thumb.png", np.zeros((6, 8), np.uint8))
    with pytest.raises(InputError) as err:
        read_frames(tmp_path)
    text = str(err.value)
    assert "\n" not in text and text.startswith(str(tmp_path / "thumb.png"))
    assert "8x6 px, unlike the 32x24 of 3 of the 4 images" in text
    assert len(list(read_frames(tmp_path, select=range(0, 3)))) == 3  # the range leaves it out


def test_as_mask_and_uniform_images(tmp_path: Path) -> None:
    img = np.zeros((10, 12), np.uint8)
    img[2:5, 3:9] = 3  # dim labels: nonzero is hand
    img[7, 1] = 250
    np.testing.assert_array_equal(segment(img, as_mask=True), img != 0)
    iio.imwrite(tmp_path / "a.png", img)
    (f,) = read_frames(tmp_path, as_mask=True)
    np.testing.assert_array_equal(f.mask, img != 0)
    uniform = [  # Otsu is undefined here; any warning would fail the test (pyproject)
        segment(np.zeros((5, 6), np.uint8)),
        segment(np.full((5, 6), 255, np.uint8)),
        segment(np.full((5, 6), 0.9)),
        segment(np.full((5, 6), 0.1)),
    ]
    assert [m.shape for m in uniform] == [(5, 6)] * 4
    assert [bool(m.all()) for m in uniform] == [False, True, True, False]
    assert [bool(m.any()) for m in uniform] == [False, True, True, False]


def test_corrupt_png_in_folder_keeps_the_sequence(tmp_path: Path) -> None:
    good = disk((20, 20), (10, 10), 5)
    iio.imwrite(tmp_path / "0000.png", good.astype(np.uint8) * 255)
    (tmp_path / "0001.png").write_bytes(PNG + b"garbage, not a PNG body")
    iio.imwrite(tmp_path / "0002.png", (~good).astype(np.uint8) * 255)
    frames = list(read_frames(tmp_path, progress=True))
    assert len(frames) == 3
    bad = frames[1]
    assert bad.index == 1 and bad.name == "0001.png"
    assert bad.image is None and bad.mask is None and not bad.ok
    assert bad.error and "\n" not in bad.error
    np.testing.assert_array_equal(frames[0].mask, good)
    np.testing.assert_array_equal(frames[2].mask, ~good)
    assert frames[0].error is None and frames[2].error is None


@pytest.mark.parametrize(
    ("name", "content"),
    [("notes.txt", b"hello"), ("broken.png", PNG + b"xx"), ("clip.mp4", b"not a video")],
)
def test_not_an_image_or_video_is_an_input_error(tmp_path: Path, name: str, content: bytes) -> None:
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(InputError) as err:
        list_inputs(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}: not an image or a video (")
    assert "\n" not in msg
    with pytest.raises(InputError):
        read_frames(p)  # raised by the call, before any frame is asked for


def test_a_broken_video_named_relatively_is_not_named_twice(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The video reader names the file by its absolute path; the message names it once, as
    given, with no fragment of its folder left inside the reason."""
    (tmp_path / "clip.mp4").write_bytes(b"not a video")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as err:
        list_inputs("clip.mp4")
    msg = str(err.value)
    assert msg.startswith("clip.mp4: not an image or a video (")
    assert str(tmp_path) not in msg and msg.count("clip.mp4") == 1


def test_missing_path_and_empty_folder(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere"
    with pytest.raises(InputError, match=r"nowhere: no such file") as err:
        list_inputs(missing)
    assert str(err.value).startswith(str(missing)) and "\n" not in str(err.value)
    (tmp_path / "truth.json").write_text("{}")
    with pytest.raises(InputError) as err:
        read_frames(tmp_path)
    assert str(err.value).startswith(f"{tmp_path}: no images") and "\n" not in str(err.value)
    assert truth_path(missing) is None


def test_single_image_is_one_frame(tmp_path: Path) -> None:
    p = tmp_path / "hand.png"
    m = disk((16, 24), (8, 12), 5)
    iio.imwrite(p, m.astype(np.uint8) * 255)
    assert list_inputs(p) == ("folder", [p])
    (f,) = read_frames(p)
    np.testing.assert_array_equal(f.mask, m)


def write_mp4(
    path: Path, frames: list[np.ndarray], fps: float = 10.0, faststart: bool = False
) -> None:
    """An H.264 MP4 of grey frames; ``faststart``: the index before the data, as streamed
    and phone videos have it (a truncated file then still opens)."""
    h, w = frames[0].shape[:2]
    gen = imageio_ffmpeg.write_frames(
        str(path),
        (w, h),
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        quality=8,
        output_params=["-movflags", "+faststart"] if faststart else None,
    )
    gen.send(None)
    for f in frames:
        gen.send(np.ascontiguousarray(np.repeat(f[:, :, None], 3, axis=2)))
    gen.close()


def test_mp4_of_a_moving_disk(tmp_path: Path) -> None:
    shape = (48, 64)
    disks = [disk(shape, (24, 14 + 9 * k), 8) for k in range(5)]
    video = tmp_path / "hand.mp4"
    write_mp4(video, [d.astype(np.uint8) * 255 for d in disks])
    assert list_inputs(video) == ("video", video)
    assert count_frames(video) == 5
    assert count_frames(video, exact=True) == 5
    frames = list(read_frames(video, progress=True))
    assert len(frames) == 5
    for k, (f, d) in enumerate(zip(frames, disks, strict=True)):
        assert isinstance(f, Frame) and f.error is None
        assert f.index == k and f.name == f"frame {k}"
        assert f.image is not None and f.image.shape == (*shape, 3)
        assert f.mask is not None and f.mask.shape == shape
        # lossy codec: the edge of the disk may move by a pixel
        assert np.count_nonzero(f.mask != d) <= 12
        rows, cols = np.nonzero(f.mask)
        assert abs(cols.mean() - (14 + 9 * k)) < 0.5 and abs(rows.mean() - 24) < 0.5
    # truth.json beside the video, not inside some folder
    assert truth_path(video) is None
    (tmp_path / "truth.json").write_text(json.dumps({"frames": 5}))
    assert truth_path(video) == tmp_path / "truth.json"


def test_a_range_of_frames_of_a_folder_or_a_video(tmp_path: Path) -> None:
    """``select`` reads the frames of a range only, numbered from its start, the names
    the input's; the count follows; a range past the end reads nothing."""
    shape = (48, 64)
    disks = [disk(shape, (24, 10 + 6 * k), 6) for k in range(7)]
    video = tmp_path / "clip.mp4"
    write_mp4(video, [d.astype(np.uint8) * 255 for d in disks])
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, d in enumerate(disks):
        iio.imwrite(folder / f"{k:04d}.png", d.astype(np.uint8) * 255)
    for src, names in (
        (video, [f"frame {k}" for k in range(7)]),
        (folder, [f"{k:04d}.png" for k in range(7)]),
    ):
        for select in (range(2, 5), range(4, 7), range(5, 10**9), range(0, 1)):
            got = list(read_frames(src, select=select))
            want = list(range(7))[select.start : select.stop]
            assert [f.index for f in got] == list(range(len(want)))
            assert [f.name for f in got] == [names[k] for k in want]
            for f, k in zip(got, want, strict=True):  # the frame's own content
                rows, cols = np.nonzero(f.mask)
                assert abs(cols.mean() - (10 + 6 * k)) < 0.5
            assert count_frames(src, select=select) == len(want)
        assert list(read_frames(src, select=range(9, 12))) == []
        assert count_frames(src, select=range(9, 12)) == 0
    with pytest.raises(ValueError, match="step 1"):
        read_frames(folder, select=range(0, 6, 2))


def test_a_truncated_video_ends_with_a_frame_that_says_so(tmp_path: Path) -> None:
    """A video cut off after its index decodes up to the cut with no decoder error; the
    frame after the last decoded one says how many of the announced frames came."""
    shape = (48, 64)
    rng = np.random.default_rng(0)  # grain, so that the frames and not the index fill the file
    grain = [rng.integers(0, 60, shape, dtype=np.uint8) for _ in range(40)]
    disks = [g + disk(shape, (24, 8 + k), 6).astype(np.uint8) * 180 for k, g in enumerate(grain)]
    whole = tmp_path / "whole.mp4"
    write_mp4(whole, disks, faststart=True)
    frames = list(read_frames(whole))
    assert len(frames) == 40 and all(f.ok for f in frames)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    assert count_frames(cut) == 40  # the container's word, not what decodes
    frames = list(read_frames(cut))
    *decoded, last = frames
    assert 0 < len(decoded) < 38 and all(f.error is None for f in decoded)
    assert last.index == len(decoded) and last.mask is None
    assert last.error == (
        f"the video ends after {len(decoded)} frames, where its container's duration gives "
        "40 (a truncated file?)"
    )
    # a range that stops before the cut, or at it, reads no such frame
    assert all(f.ok for f in read_frames(cut, select=range(0, 5)))
    assert all(f.ok for f in read_frames(cut, select=range(0, len(decoded))))


def test_a_video_with_a_longer_audio_track_is_not_called_truncated(tmp_path):
    """The container's duration is the longest stream's: with 4 s of sound beside 3 s of
    pictures the video is whole, and no frame says otherwise."""
    import subprocess

    video = tmp_path / "talk.mp4"
    ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    cmd = [
        ffmpeg,
        "-v",
        "error",
        "-y",
        "-f",
        "lavfi",
        "-i",
        "testsrc=size=64x48:rate=10:duration=3",
    ]
    cmd += ["-f", "lavfi", "-i", "anullsrc=r=8000:cl=mono", "-map", "0:v", "-map", "1:a"]
    cmd += ["-t", "4", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-c:a", "aac", str(video)]
    subprocess.run(cmd, check=True, capture_output=True)
    frames = list(read_frames(video))
    assert len(frames) == 30 and all(f.error is None for f in frames)


def test_partial_read_of_a_video_stops_cleanly(tmp_path: Path) -> None:
    video = tmp_path / "long.mp4"
    write_mp4(video, [np.full((32, 32), 10 * k, np.uint8) for k in range(20)])
    it = read_frames(video)
    first = [next(it) for _ in range(3)]
    it.close()
    assert [f.index for f in first] == [0, 1, 2]


# ----------------------------------------------------------------------------- figures


def test_skeleton_is_mediapipes() -> None:
    assert len(MEDIAPIPE_CONNECTIONS) == 21
    assert len(set(MEDIAPIPE_CONNECTIONS)) == 21
    # a tree over the 21 keypoints plus the palm's loop (0-5-9-13-17-0): 21 edges, 21 nodes
    nodes = {i for e in MEDIAPIPE_CONNECTIONS for i in e}
    assert nodes == set(range(21))
    for finger in range(5):
        base = 1 + 4 * finger
        for j in range(base, base + 3):
            assert (j, j + 1) in MEDIAPIPE_CONNECTIONS
    assert {(0, 1), (0, 5), (0, 17), (5, 9), (9, 13), (13, 17)} <= set(MEDIAPIPE_CONNECTIONS)


def test_overlay_outline_and_keypoints() -> None:
    shape = (60, 80)
    image = disk(shape, (30, 40), 18).astype(np.uint8) * 255
    model = disk(shape, (28, 44), 15)
    out = overlay_image(image, model, None)
    assert out.shape == (*shape, 3) and out.dtype == np.uint8
    edge = find_boundaries(model, mode="thick")
    assert edge.any()
    assert np.all(out[edge] == MODEL_COLOUR)
    # away from the outline the input is shown in grey
    rest = ~edge
    assert np.all(out[rest, 0] == image[rest]) and np.all(out[rest, 1] == image[rest])
    # keypoints are drawn (and NaN / off-image points are skipped without error)
    kp = np.column_stack([np.linspace(10, 70, 21), np.linspace(5, 55, 21)])
    kp[3] = np.nan
    kp[20] = (500.0, -300.0)
    with_kp = overlay_image(image, None, kp, truth_keypoints=kp + 2.0)
    assert np.count_nonzero(np.any(with_kp != overlay_image(image, None, None), axis=2)) > 21
    u, v = kp[10]
    assert tuple(with_kp[int(round(v)), int(round(u))]) != (image[int(v), int(u)],) * 3
    with pytest.raises(ValueError):
        overlay_image(image, model[:-1], None)


def test_overlay_video_has_all_frames_and_odd_sizes_pad(tmp_path: Path) -> None:
    shape = (45, 61)  # odd: padded to 46 x 62
    frames = [
        overlay_image(disk(shape, (22, 10 + 8 * k), 7).astype(np.uint8) * 255, None, None)
        for k in range(6)
    ]
    out = tmp_path / "overlay.mp4"
    write_overlay_video(out, iter(frames), fps=12.0)
    assert out.is_file() and hidden(tmp_path) == []
    assert count_frames(out, exact=True) == 6
    back = [f.image for f in read_frames(out)]
    assert len(back) == 6
    assert back[0].shape == (46, 62, 3)
    # content survives the codec: the disk's centre moves right
    cols = [np.nonzero(b[:45, :61, 0] > 128)[1].mean() for b in back]
    assert np.allclose(cols, [10 + 8 * k for k in range(6)], atol=1.0)
    # a failed write leaves neither the file nor a temporary one
    bad = tmp_path / "bad.mp4"
    with pytest.raises(ValueError):
        write_overlay_video(bad, [frames[0], frames[1][:-2]])
    with pytest.raises(ValueError):
        write_overlay_video(tmp_path / "none.mp4", [])
    assert not bad.exists() and not (tmp_path / "none.mp4").exists()
    assert hidden(tmp_path) == []


def test_overlay_strip(tmp_path: Path) -> None:
    frames = [np.full((30, 40, 3), 20 * k, np.uint8) for k in range(10)]
    out = tmp_path / "strip.png"
    write_overlay_strip(out, frames, every=3, columns=2, labels=[f"t={k}" for k in range(10)])
    assert out.read_bytes().startswith(PNG) and hidden(tmp_path) == []
    img = iio.imread(out)
    # frames 0, 3, 6, 9 (grey levels 0, 60, 120, 180) in a 2 x 2 grid, in reading order:
    # wider than two tiles, taller than two, each quadrant's tile (below its label) the
    # frame it should hold
    assert img.shape[1] >= 80 and img.shape[0] >= 60
    h, w = img.shape[:2]
    for (r, c), level in zip([(0, 0), (0, 1), (1, 0), (1, 1)], (0, 60, 120, 180), strict=True):
        y, x = int((r + 0.8) * h / 2), int((c + 0.5) * w / 2)
        assert abs(int(img[y, x, 0]) - level) <= 2, (r, c, img[y, x])
    with pytest.raises(ValueError):
        write_overlay_strip(tmp_path / "x.png", frames, labels=["a"])
    assert not (tmp_path / "x.png").exists()


def random_tree(
    rng: np.random.Generator, n: int, beam: int, reinit: int
) -> tuple[list[list[tuple[float, int | None]]], list[int]]:
    tree: list[list[tuple[float, int | None]]] = []
    for k in range(n):
        m = int(rng.integers(1, beam + 1))
        post = rng.random(m)
        post /= post.sum()
        if k in (0, reinit):
            tree.append([(float(p), None) for p in post])
        else:
            tree.append([(float(p), int(rng.integers(len(tree[-1])))) for p in post])
    best = [0] * n
    best[-1] = int(np.argmax([p for p, _ in tree[-1]]))
    for k in range(n - 1, 0, -1):
        parent = tree[k][best[k]][1]
        best[k - 1] = parent if parent is not None else int(np.argmax([p for p, _ in tree[k - 1]]))
    return tree, best


def test_plot_beam_tree(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    tree, best = random_tree(rng, 120, 10, reinit=47)
    out = tmp_path / "beam.png"
    plot_beam_tree(out, tree, best, frame_numbers=list(range(100, 220)), title="beam")
    assert out.read_bytes().startswith(PNG) and hidden(tmp_path) == []
    assert iio.imread(out).shape[1] > 800  # widened for 120 frames
    short, best_short = random_tree(rng, 3, 4, reinit=2)
    plot_beam_tree(tmp_path / "short.png", short, best_short)
    assert (tmp_path / "short.png").is_file()
    bad_parent = [list(h) for h in short]
    bad_parent[1][0] = (bad_parent[1][0][0], len(short[0]))
    for args in [(bad_parent, best_short), (short, best_short[:-1]), (short, [99, 0, 0])]:
        with pytest.raises(ValueError):
            plot_beam_tree(tmp_path / "bad.png", *args)
    assert not (tmp_path / "bad.png").exists() and hidden(tmp_path) == []
    # a long sequence takes rows of at most TREE_ROW (120) frames: no wider than one row
    # of 120 frames, four rows tall
    long, best_long = random_tree(rng, 3 * TREE_ROW + 1, 10, reinit=200)
    plot_beam_tree(tmp_path / "long.png", long, best_long)
    h1, w1 = iio.imread(out).shape[:2]
    h4, w4 = iio.imread(tmp_path / "long.png").shape[:2]
    assert w4 <= w1 and h4 > 3 * h1


def test_frame_rate_of_a_video_and_none_for_images(tmp_path):
    from artipose.frames import frame_rate

    video = tmp_path / "clip.mp4"
    write_mp4(video, [np.full((32, 32), 20 * k, np.uint8) for k in range(6)], fps=25.0)
    assert frame_rate(video) == pytest.approx(25.0)
    iio.imwrite(tmp_path / "0000.png", np.zeros((8, 8), np.uint8))
    assert frame_rate(tmp_path) is None and frame_rate(tmp_path / "0000.png") is None
    assert frame_rate(tmp_path / "missing.mp4") is None
