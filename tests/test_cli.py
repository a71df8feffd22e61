"""The gard command line: map tools and the benchmark's output shape."""
import json

import numpy as np
import pytest

from pygard import bench
from pygard.cli import main
from pygard.core import MotionRestrictionMap, SpringForceMap


def test_map_make_info_render(tmp_path, capsys):
    out = tmp_path / "c.npz"
    png = tmp_path / "c.png"
    assert main(["map", "make", "--curve", "x**2 + y**2 - 40**2", "--extent", "-50", "50", "-50", "50",
                 "--res-mm", "0.5", "--band-mm", "1.0", "-o", str(out), "--png", str(png)]) == 0
    made = json.loads(capsys.readouterr().out)
    assert made["permitted_mm2"] == pytest.approx(2 * np.pi * 40 * 1.0, rel=0.05)
    assert png.exists()
    assert main(["map", "info", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["cells"] == [200, 200] and info["spring_bytes"] > 0
    assert main(["map", "render", str(out), "-o", str(tmp_path / "r.png"), "--zone-mm", "5"]) == 0
    m = MotionRestrictionMap.load(out)
    assert m.permitted_at(40, 0) and not m.permitted_at(0, 0)


def test_map_make_from_rom_recording(tmp_path, capsys):
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    rec = tmp_path / "rom.csv"
    np.savetxt(rec, np.column_stack([100 + 50 * np.cos(t), 100 + 30 * np.sin(t)]), delimiter=",")
    assert main(["map", "make", "--rom", str(rec), "--extent", "0", "200", "0", "200", "--res-mm", "1",
                 "-o", str(tmp_path / "r.npz")]) == 0
    made = json.loads(capsys.readouterr().out)
    assert made["permitted_mm2"] == pytest.approx(np.pi * 50 * 30, rel=0.03)


def test_bad_input_gives_one_clear_line(tmp_path, capsys):
    assert main(["map", "info", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gard: error:") and "missing.npz" in err


def test_step_timing_reports_percentiles_on_a_small_map():
    m = MotionRestrictionMap(400, 400, 0.25)
    m.rect(10, 49.5, 90, 50.5)
    s = SpringForceMap(m, 6.0)
    r = bench.time_steps(m, s, "aan_soft", n=500, start=(50.0, 50.0))
    assert set(r) >= {"median", "p99", "p9999", "max"}
    assert 0 < r["median"] <= r["p99"] <= r["max"]
