"""The PNGs: written, decodable, of the size the figure promises; the frame picture for an animation source."""

import importlib.util
import struct
from pathlib import Path

import numpy as np
import pytest
from sample_shot import run_sample_shot

from usdretarget.plot.curves import curves_size, frame_axis, save_curves
from usdretarget.usd.retargeted_shot import busiest, capture_at, frame_pose, load_retargeted
from usdretarget.plot.mesh import FRAME_HEIGHT, FRAME_WIDTH, front_view, save_frame, shaded_triangles


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the PNG header; fails unless the file is a PNG that matplotlib decodes."""
    import matplotlib.image as mpimg

    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", f"{path} is not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    pixels = mpimg.imread(str(path))
    assert pixels.shape[:2] == (height, width)
    assert np.ptp(pixels[..., :3]) > 0.5  # something was drawn, not a blank canvas
    return width, height


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    return load_retargeted(run_sample_shot(tmp_path_factory.mktemp("plotpics") / "shot"))


def test_curves_png_has_the_expected_size(shot, tmp_path):
    for count in (1, 4):
        out = save_curves(shot, busiest(shot.values, count), tmp_path / f"c{count}.png")
        assert png_size(out) == curves_size(count)
    assert curves_size(4) == (1200, 4 * 180 + 220)


def test_frame_png_has_the_expected_size(shot, tmp_path):
    out = save_frame(frame_pose(shot, 108), capture_at(shot, 108), tmp_path / "f.png")
    assert png_size(out) == (FRAME_WIDTH, FRAME_HEIGHT)


def test_front_view_and_painter_order():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 5], [1, 0, 5], [0, 1, 5]], dtype=float)
    tris = np.array([[3, 4, 5], [0, 1, 2]])
    xy, depth = front_view(pts, "Y")
    assert xy.tolist()[1] == [1.0, 0.0] and depth.tolist() == [0, 0, 0, 5, 5, 5]
    polys, shade = shaded_triangles(pts, tris, "Y")
    np.testing.assert_array_equal(polys[0], xy[[0, 1, 2]])  # the far triangle is drawn first
    np.testing.assert_allclose(shade, 1.0)  # both face the viewer
    xy_z, depth_z = front_view(pts, "Z")
    assert xy_z.tolist()[3] == [0.0, 5.0] and depth_z.tolist()[2] == -1.0


def test_segmented_shots_use_frame_indices():
    x, gaps = frame_axis(np.array([1.0, 2, 3, 4, 100, 101, 102]))
    assert x.tolist() == [0, 1, 2, 3, 4, 5, 6] and gaps.tolist() == [4]
    x, gaps = frame_axis(np.arange(1.0, 11.0))
    assert x.tolist() == list(range(1, 11)) and gaps.size == 0


def _parameter_source_module():
    path = Path(__file__).resolve().parents[1] / "nodes" / "test_parameter_source.py"
    spec = importlib.util.spec_from_file_location("parameter_source_shot", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_curves_source_and_character_without_mesh(tmp_path):
    from usdretarget.cli import main

    source = _parameter_source_module()
    shot_path, _ = source._write_shot(tmp_path, "generative")
    assert main(["-q", "run", str(shot_path), "--no-progress"]) == 0
    shot = load_retargeted(shot_path)
    capture = capture_at(shot, 50.0)  # a frame where tracking was lost
    assert capture.kind == "curves" and capture.prim_path == "/Actor/Curves" and not capture.valid.any()
    capture = capture_at(shot, 20.0)
    w, _ = source._curves()
    np.testing.assert_allclose(capture.values[:4], w[20], rtol=1e-6)
    pose = frame_pose(shot, 20.0)
    assert pose.points is None and set(pose.controls) == set(source.TARGET)  # no mesh: values only
    out = save_frame(pose, capture, tmp_path / "f.png")
    assert png_size(out) == (FRAME_WIDTH, FRAME_HEIGHT)
