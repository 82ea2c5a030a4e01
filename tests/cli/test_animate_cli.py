"""``flexrun animate``: frames, options, bad output names."""

from __future__ import annotations

import shutil

import pytest
from click.testing import CliRunner

from flexrun.cli import main

SHORT = "solver.t_end=0.5"


def animate(*args):
    return CliRunner().invoke(main, ["animate", *map(str, args)])


def test_gif_with_frame_rate_and_duration(simulate_case, tmp_path):
    from PIL import Image

    res = simulate_case("model1_bangbang", SHORT)
    out = tmp_path / "arm.gif"
    r = animate(res, "-o", out, "--fps", 8, "--duration", 0.5, "--dpi", 30)
    assert r.exit_code == 0, r.output
    assert "4 frames at 8 fps" in r.output and "deflection x" in r.output
    with Image.open(out) as im:
        assert im.n_frames == 4


@pytest.mark.parametrize("name, message", [
    ("arm.avi", "unknown animation format"),
    ("arm.mp4", "needs ffmpeg"),
])
def test_bad_output_exits_2_and_writes_nothing(simulate_case, tmp_path, name, message,
                                               monkeypatch):
    if name.endswith(".mp4"):
        monkeypatch.setattr(shutil, "which", lambda _: None)
    res = simulate_case("model1_bangbang", SHORT)
    r = animate(res, "-o", tmp_path / name, "--fps", 2, "--duration", 0.5)
    assert r.exit_code == 2 and message in r.output
    assert not any(p.name != res.name for p in tmp_path.iterdir())
