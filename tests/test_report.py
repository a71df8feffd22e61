"""gard report on both plants: the table, the error budget, what the hardware plant does not
model, deterministic numbers for a seed, parallel runs identical to a serial run; gard demo's
summary counts what it shows; the --plant options of gard sim and gard report."""
import json
import os
import re

import numpy as np
import pytest

from gard_emulator import plant as P
from pygard.sim import report as R
from pygard.sim import scenario
from pygard.cli import main
from pygard.errors import GardInvalidArgument

SMALL = 0.1   # scenario durations x this (at least 2 s): the checks are of the report, not the figures


def _metrics(results):
    return {k: json.dumps(v[0], sort_keys=True, default=float) for k, v in results.items()}


def test_parallel_runs_give_what_a_serial_run_gives():
    """Scenarios on both plants in 2 processes and in 1: bit for bit the same metrics (every
    run is a function of its scenario, plant and seed alone)."""
    tasks = [(n, p, SMALL, None, "hil", False, False) for n in ("transparent_30kg", "aan_hard_hand_3p8N")
             for p in ("ideal", "hardware")]
    serial = R.run_tasks(tasks, 1, progress=lambda s: None)
    parallel = R.run_tasks(tasks, 2, progress=lambda s: None)
    assert _metrics(serial) == _metrics(parallel)
    # ... and the plants differ (the comparison above can fail)
    assert _metrics(serial)[("transparent_30kg", "ideal")] != _metrics(serial)[("transparent_30kg", "hardware")]


def test_a_run_forked_from_the_booted_device_is_the_run_that_boots_its_own():
    """gard report boots each plant's device once and forks every run from it; scenario.run
    boots for its run. The same metrics and telemetry, bit for bit — also for the second run
    forked from the same booted device (the first left it as it was)."""
    names = ("aan_hard_circle_7p7N", "transparent_5kg")
    tasks = [(n, p, SMALL, None, "hil", False, True) for n in names for p in ("ideal", "hardware")]
    forked = R.run_tasks(tasks, 1, progress=lambda s: None)
    assert {p for (p, _) in R.BOOT_CPU_S} >= {"ideal", "hardware"}
    for n in names:
        for p in ("ideal", "hardware"):
            own = scenario.run(R._scenario(n, p, SMALL))
            tel = own.pop("_telemetry")
            own.pop("_built")
            res, kept = forked[(n, p)]
            assert json.dumps(res, sort_keys=True, default=float) == json.dumps(own, sort_keys=True, default=float)
            for k, v in kept.items():
                assert np.array_equal(v, getattr(tel, k)), (n, p, k)


def test_an_error_in_a_forked_run_is_raised_here_and_stops_the_others(monkeypatch):
    from pygard.errors import GardStateError

    def fails(sc, *a, **k):
        raise GardStateError(f"{sc['name']}: no such luck")

    monkeypatch.setattr(scenario, "run_on", fails)
    tasks = [(n, "ideal", SMALL, None, "hil", False, False) for n in ("transparent_5kg", "transparent_10kg")]
    with pytest.raises(GardStateError, match="no such luck"):
        R.run_tasks(tasks, 2, progress=lambda s: None)
    with pytest.raises(ChildProcessError):   # no run left behind
        os.waitpid(-1, os.WNOHANG)


def test_docs_get_the_findings_between_their_markers_and_nothing_else(tmp_path):
    doc = tmp_path / "experiments.md"
    doc.write_text("# Title\n\nprose\n")
    with pytest.raises(GardInvalidArgument, match="needs one line"):   # refused before any run
        R.run_all(tmp_path / "r", progress=lambda s: None, docs=doc)
    assert not (tmp_path / "r").exists()
    with pytest.raises(GardInvalidArgument, match="the whole report"):
        R.run_all(tmp_path / "r", progress=lambda s: None, docs=doc, quick=True)
    doc.write_text(f"# Title\n\nbefore\n{R.DOCS_BEGIN}\nold table\n{R.DOCS_END}\nafter\n")
    R.write_docs(doc, ["| new | table |", ""])
    assert doc.read_text() == f"# Title\n\nbefore\n{R.DOCS_BEGIN}\n| new | table |\n{R.DOCS_END}\nafter\n"


def test_hardware_numbers_are_deterministic_for_a_seed_and_change_with_it():
    sc = scenario.load(R.SCENARIOS / "aan_hard_circle_7p7N.toml")
    sc["duration_s"] = 2.0
    scenario.set_plant(sc, "hardware")
    a = scenario.run(dict(sc))
    b = scenario.run(dict(sc))
    keys = ("mae_mm", "handle_mae_mm", "handle_max_outside_mm", "vel_mae_mm_s", "ideal_mean_mm", "mean_force_n")
    assert [a[k] for k in keys] == [b[k] for k in keys]
    sc["seed"] = 2
    c = scenario.run(dict(sc))
    assert [a[k] for k in keys] != [c[k] for k in keys]


@pytest.fixture(scope="module")
def small_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    rows = R.run_all(out, progress=lambda s: None, names=["powered_circle", "transparent_30kg",
                                                          "aan_hard_circle_7p7N"], scale=SMALL, jobs=2)
    return out, rows


def test_the_table_shows_both_plants_and_the_paper(small_report):
    out, rows = small_report
    assert [r["what"] for r in rows] == ["Fig. 6 Powered circle MAE", "Table 2 30 kg velocity MAE x",
                                         "Table 2 30 kg velocity MAE y", "Table 3 circle 7.7 N MAE"]
    md = (out / "report.md").read_text()
    assert "| experiment | paper | unit | ours, ideal | ours, hardware | hardware, at the handle |" in md
    for r in rows:
        assert set(r["plants"]) == {"ideal", "hardware"}
    # every summary line agrees with the rows above it
    for plant in ("ideal", "hardware"):
        n_ok = sum(r["plants"][plant]["ok"] for r in rows)
        assert f"{plant} plant: {n_ok} of {len(rows)} figures at or better than the paper." in md
        cells = re.findall(r"\| ([^|]*) (ok|\*\*missed\*\*) ", md)
        assert len(cells) == 2 * len(rows)
    res = json.loads((out / "results.json").read_text())
    assert set(res["identified"]) == {"ideal", "hardware"}
    assert (out / "hardware" / "powered_circle" / "metrics.json").exists()
    assert json.loads((out / "hardware" / "powered_circle" / "metrics.json").read_text())["plant"] == "hardware"
    # the store's clinical metrics, one row per scenario and shown plant (not the budget's runs)
    clinical = md.split("## Clinical kinematic metrics per scenario")[1]
    shown = re.findall(r"^\| (\w+) \((\w+)\) \|", clinical, re.M)
    assert sorted(shown) == sorted((n, p) for n in ("powered_circle", "transparent_30kg", "aan_hard_circle_7p7N")
                                   for p in ("ideal", "hardware"))
    for png in R.PLOTS:
        if png != "fig10_spring.png":                      # (its scenario is not in this small report)
            assert (out / png).stat().st_size > 5000, png
            assert f"]({png})" in md


def test_the_error_budget_switches_each_imperfection_on_alone(small_report):
    out, rows = small_report
    for r in rows:
        assert set(r["budget"]) == set(P.IMPERFECTIONS)
        for t, b in r["budget"].items():
            # the delta is the ideal+<t> run's figure minus the ideal plant's
            assert b["delta"] == pytest.approx(b["value"] - r["plants"]["ideal"]["ours"])
        assert r["why"]
    md = (out / "report.md").read_text()
    assert "## Error budget" in md and "| +velocity_loop | +encoder |" in md
    t2 = next(r for r in rows if r["what"] == "Table 2 30 kg velocity MAE x")
    # the measured velocity's noise on the hardware plant comes from the encoder estimate
    assert t2["budget"]["encoder"]["delta"] > 0.05 and "encoder" in t2["why"]
    # handle-only imperfections do not move what the encoders see in Powered (no force) ...
    pc = next(r for r in rows if r["scenario"] == "powered_circle")
    for t in ("lead_error", "compliance"):
        assert abs(pc["budget"][t]["delta"]) < 1e-4


def test_far_below_the_paper_says_what_is_not_modelled(small_report):
    out, rows = small_report
    md = (out / "report.md").read_text()
    for r in rows:
        hw = r["plants"]["hardware"]["ours"]
        far = hw * R.FAR_BELOW <= r["paper"]
        assert bool(r["not_modelled"]) == far, r["what"]
        if far:
            assert r["what"] in md.split("## Where the hardware plant is still far below the paper")[1]


def test_report_plant_options_are_checked(tmp_path, capsys):
    for argv, why in ((["--plant", "fast"], "unknown profile 'fast'"),
                      (["--plant", "hardware", "--via", "device"], "ideal plant only"),
                      (["--jobs", "0"], "--jobs must be >= 1")):
        assert main(["report", "-o", str(tmp_path / "r"), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and why in err[0], err
    assert not (tmp_path / "r").exists()


def test_sim_runs_a_scenario_on_the_plant_given(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('name = "t"\nduration_s = 1.0\nplant = "ideal+backlash"\n[map]\nshape = "circle"\n'
                 '[mode]\nname = "powered"\n')
    assert main(["sim", str(f)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "ideal+backlash"
    assert main(["sim", str(f), "--plant", "hardware"]) == 0
    assert json.loads(capsys.readouterr().out)["plant"] == "hardware"
    assert main(["sim", str(f), "--plant", "hardware+warp"]) == 2
    assert "unknown imperfection 'warp'" in capsys.readouterr().err
    f.write_text('name = "t"\nduration_s = 1.0\nplant = 3\n[map]\nshape = "circle"\n[mode]\nname = "powered"\n')
    assert main(["sim", str(f)]) == 2
    assert "plant: must be a plant profile" in capsys.readouterr().err


def test_demo_summary_counts_what_it_shows(capsys):
    from pygard.sim import demo

    demo.main(quick=True)
    out = capsys.readouterr().out
    lines = out.splitlines()
    # a counted row's status is "ok" or "MISSED", at the end or before its note in parentheses
    status = re.compile(r"\s(ok|MISSED)(\s+\(.*\))?$")
    counted = [ln for ln in lines if status.search(ln.rstrip())]
    shown = [ln for ln in lines if "(comparison, not counted)" in ln]
    assert shown and not any(status.search(ln.rstrip()) for ln in shown)
    m = re.search(r"(\d+) of (\d+) figures at or better than the target \((\d+) rows? shown for comparison only\)",
                  out)
    assert m, out[-300:]
    assert int(m.group(2)) == len(counted)
    assert int(m.group(1)) == sum(status.search(ln.rstrip()).group(1) == "ok" for ln in counted)
    assert int(m.group(3)) == len(shown)
