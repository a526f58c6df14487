"""render_output: the video opens with one frame per mapped frame; folders; output policy."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tcmap_cli.errors import InputError, OutputError
from tcmap_cli.render import FrameRenderer, load_output, render_output, target_palette
from tests.render.conftest import K_MAPPED, PI_TC, points_at, tiny_target, write_control_folder

SIZE = (640, 360)


def _read_video(path):
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), path
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    return frames, fps


def test_video_has_one_frame_per_mapped_frame(map_folder, tmp_path):
    seen = []
    res = render_output(map_folder, tmp_path / "v.mp4", fps=12, size=SIZE,
                        on_start=seen.append, on_frame=lambda: seen.append("f"))  # fmt: skip
    assert res.kind == "video" and res.n_frames == K_MAPPED  # frames 0..5, 2 skipped
    assert seen == [5, "f", "f", "f", "f", "f"]
    frames, fps = _read_video(res.path)
    assert len(frames) == 5 and fps == pytest.approx(12)
    assert frames[0].shape == (360, 640, 3)
    # H.264 keeps the map colours (within compression error) at the points of frame k = 4
    r = FrameRenderer(load_output(map_folder), SIZE)
    c, rr = np.round(r.pixel_of(0, points_at(4))).astype(int).T
    expect = target_palette(tiny_target().vertices)[PI_TC].astype(int)
    np.testing.assert_allclose(frames[3][rr, c].astype(int), expect, atol=14)
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary left


def test_compare_and_control_videos(compare_folder, tmp_path):
    res = render_output(compare_folder, size=SIZE)
    assert res.path == compare_folder / "video.mp4"
    assert len(_read_video(res.path)[0]) == 5
    run = write_control_folder(tmp_path / "run")
    assert len(_read_video(render_output(run, size=SIZE).path)[0]) == 5


def test_frames_folder_and_single_frame(map_folder, tmp_path):
    res = render_output(map_folder, tmp_path / "frames", size=SIZE)
    names = sorted(p.name for p in res.path.iterdir())
    assert names == [f"frame_{k:06d}.png" for k in (0, 1, 3, 4, 5)]
    img = cv2.imread(str(res.path / "frame_000003.png"))
    assert img.shape == (360, 640, 3)
    one = render_output(map_folder, frame=3, size=SIZE)
    assert one.path == map_folder / "frame_000003.png" and one.kind == "image"
    np.testing.assert_array_equal(cv2.imread(str(one.path)), img)


def test_existing_output_needs_overwrite(map_folder, tmp_path):
    dest = tmp_path / "v.mp4"
    dest.write_bytes(b"keep me")
    with pytest.raises(InputError, match=r"v.mp4: output file exists \(use --overwrite"):
        render_output(map_folder, dest, size=SIZE)
    assert dest.read_bytes() == b"keep me"
    render_output(map_folder, dest, size=SIZE, overwrite=True)
    assert len(_read_video(dest)[0]) == 5
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "old.png").write_bytes(b"x")
    with pytest.raises(
        InputError, match=r"frames: output folder exists and is not empty \(use --overwrite\)"
    ):
        render_output(map_folder, frames, size=SIZE)
    render_output(map_folder, frames, size=SIZE, overwrite=True)
    assert not (frames / "old.png").exists() and len(list(frames.iterdir())) == 5


def test_never_writes_onto_the_input(compare_folder):
    with pytest.raises(
        OutputError, match=r"tc: output folder would overwrite the input .*maps.npz"
    ):
        render_output(compare_folder, compare_folder / "tc", size=SIZE, overwrite=True)
    with pytest.raises(OutputError, match="cmp: output folder would overwrite the input"):
        render_output(compare_folder / "tc", compare_folder, size=SIZE, overwrite=True)
    assert (compare_folder / "tc" / "maps.npz").is_file()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frame": 2}, r"--frame 2: frame 2 of .* was not mapped \(empty mask"),
        ({"frame": 9}, r"--frame 9: out of range for .* \(frame k = 0..5\)"),
        ({"frame": 1, "dest": "x.mp4"}, "--frame writes one image"),
        ({"dest": "x.png"}, "one image needs --frame"),
        ({"dest": "x.avi"}, "unknown video format '.avi'"),
        ({"fps": 0.0}, "--fps 0.0: expected 0.1 to 240"),
    ],
)
def test_bad_requests(map_folder, tmp_path, kwargs, match):
    if "dest" in kwargs:
        kwargs["dest"] = tmp_path / kwargs["dest"]
    with pytest.raises(InputError, match=match):
        render_output(map_folder, size=SIZE, **kwargs)
    assert not list(tmp_path.glob("x.*"))


def test_not_an_output_folder(tmp_path):
    with pytest.raises(InputError, match="no such output folder"):
        render_output(tmp_path / "nope")
    with pytest.raises(InputError, match="not a tcmap output folder"):
        render_output(tmp_path)
    (tmp_path / "maps.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"maps.npz: not a readable .npz file"):
        render_output(tmp_path)
    np.savez(tmp_path / "maps.npz", stamp=np.zeros(2))
    with pytest.raises(InputError, match=r"maps.npz: missing arrays frame_index"):
        render_output(tmp_path)
