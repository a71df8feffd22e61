"""The scenario runner (gard sim) and the report, on small scenarios."""
import json

import numpy as np
import pytest

from pygard.sim import scenario
from pygard.cli import main
from pygard.errors import GardInvalidArgument


def test_scenario_runs_hil_and_writes_metrics_and_telemetry(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('''
name = "tiny"
seed = 3
duration_s = 1.5
[map]
shape = "circle"
[mode]
name = "powered"
[params]
path_speed_mm_s = 40.0
''')
    assert main(["sim", str(f), "-o", str(tmp_path / "out")]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["name"] == "tiny" and m["final_state"] == "running" and m["faults"] == []
    assert m["mae_mm"] <= 0.012 and m["mean_speed_mm_s"] == pytest.approx(40.0, rel=0.1)
    tel = np.load(tmp_path / "out" / "telemetry.npz")
    assert tel["pos_mm"].shape == (1500, 2)
    # the firmware's view of the position matches the emulator's truth to an encoder count or two
    assert np.max(np.abs(tel["pos_mm"] - tel["true_pos_mm"])) < 0.2


def test_scenario_faults_and_patients_are_applied(tmp_path):
    sc = {"name": "f", "duration_s": 1.0, "map": {"workspace": True}, "mode": {"name": "transparent"},
          "patient": {"kind": "constant", "force_n": [5.0, 0.0]},
          "faults": [{"kind": "DriverSilent", "at_s": 0.5, "args": {"node_id": 2}}]}
    res = scenario.run(sc)
    assert res["final_state"] == "protective_stop"
    assert "drive_comm" in " ".join(res["faults"]).lower().replace(" ", "_")


def test_bad_scenarios_are_rejected_with_the_reason(tmp_path):
    bad = tmp_path / "b.toml"
    bad.write_text('name = "x"\nduration_s = 1\n[map]\nshape = "circle"\n')
    with pytest.raises(GardInvalidArgument, match="\\[mode\\]: missing \\(required\\)"):
        scenario.load(bad)
    bad.write_text('name = "x"\nduration_s = 1\n[map]\nshape = "circle"\n[mode]\nname="powered"\n[params]\nwarp = 9\n')
    with pytest.raises(GardInvalidArgument, match="\\[params\\] warp: unknown key"):
        scenario.load(bad)
    bad.write_text("name = ")
    with pytest.raises(GardInvalidArgument, match="not a valid scenario"):
        scenario.load(bad)


def test_a_scenario_over_canopen_matches_the_direct_run():
    """The same scenario through pygard.device (CANopen, virtual bus) gives
    the paper's figures too."""
    sc = scenario.load(__import__("pathlib").Path(__file__).parent.parent / "scenarios" / "powered_circle.toml")
    sc["duration_s"] = 3.0
    dev = scenario.run(sc, via="device")
    assert dev["via"] == "device" and dev["final_state"] == "running" and dev["telemetry_rows"] > 250
    assert dev["mae_mm"] <= 0.012 and dev["mean_speed_mm_s"] == pytest.approx(50.0, rel=0.05)


def test_every_bundled_scenario_parses():
    from pygard.sim.report import ROWS, SCENARIOS

    for name in {r[0] for r in ROWS}:
        sc = scenario.load(SCENARIOS / f"{name}.toml")
        scenario.build(sc)


def test_report_builds_with_the_paper_table(tmp_path):
    """Every row of the paper's table, on both plants (short runs, no budget)."""
    from pygard.sim import report

    rows = report.run_all(tmp_path, progress=lambda s: None, via="hil", budget=False, scale=0.1, jobs=2)
    assert len(rows) == len(report.ROWS)
    md = (tmp_path / "report.md").read_text()
    assert "| Fig. 6 Powered circle MAE |" in md and "Table 3" in md
    for png in ("fig6_powered.png", "table2_transparent.png", "fig8_fig9_restriction.png", "fig10_spring.png"):
        assert (tmp_path / png).stat().st_size > 5000
    by = {r["what"]: r for r in rows}
    for plant in ("ideal", "hardware"):
        assert by["Fig. 6 Powered circle MAE"]["plants"][plant]["ok"]
        assert by["Fig. 10 spring zone R^2 vs Hooke"]["plants"][plant]["ok"]
