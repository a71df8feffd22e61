"""Strict scenario files (issue 10): unknown keys and wrong types refused
with the key path, files confined to the scenario's folder and never echoed,
bounded reads, C-core refusals naming the parameter, unknown fault kinds
refused for both runners; and a fuzz of the loader."""
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pygard.sim import scenario
from pygard.errors import GardInvalidArgument

BASE = 'name = "x"\nduration_s = 1.0\n[map]\nworkspace = true\n[mode]\nname = "transparent"\n'
ROOT = Path(__file__).resolve().parent.parent


def load_text(tmp_path, text, name="s.toml", **kw):
    p = tmp_path / name
    p.write_text(text)
    return scenario.load(p, **kw)


@pytest.mark.parametrize("text, says", [
    # the findings
    (BASE + '[patient]\nkind = "constant"\nforce_nn = [1.0, 2.0]\n',
     "[patient] force_nn: unknown key (did you mean force_n?)"),
    (BASE.replace("workspace = true\n", "workspace = true\nzone_m = 12.0\n"),
     "[map] zone_m: unknown key (did you mean zone_mm in [spring]?)"),
    (BASE + "[mpa]\nshape = 'circle'\n", "[mpa]: unknown table (did you mean [map]?)"),
    (BASE.replace("duration_s", "durration_s"), "durration_s: unknown key (did you mean duration_s?)"),
    (BASE.replace("duration_s = 1.0", "duration_s = true"), "duration_s: must be a number in (0, 3600] s, got true"),
    ('seed = 1.5\n' + BASE, "seed: must be a whole number in [0, 4294967295], got 1.5"),
    (BASE + "[params]\npath_dir = [1.0]\n", "[params] path_dir: must be 2 numbers"),
    # more of the same kind
    ('seed = true\n' + BASE, "seed: must be a whole number"),
    (BASE.replace("duration_s = 1.0", "duration_s = 1e9"), "duration_s: must be a number in (0, 3600]"),
    (BASE.replace("duration_s = 1.0", "duration_s = nan"), "duration_s: must be a number"),
    (BASE.replace("duration_s = 1.0", 'duration_s = "10"'), "duration_s: must be a number"),
    (BASE.replace('name = "x"\n', ""), "name: missing (required)"),
    (BASE.replace('name = "transparent"', 'name = "transparant"'), "[mode] name: must be one of"),
    (BASE.replace("workspace = true", "workspace = false"), "[map] workspace: must be true"),
    (BASE.replace("workspace = true", 'workspace = true\nshape = "circle"'), "[map]: needs exactly one of"),
    (BASE.replace("workspace = true", "res_mm = 1.0"), "[map]: needs exactly one of"),
    (BASE.replace("workspace = true", 'area = "x < 1"\nband_mm = 2.0'), "[map] band_mm: does not apply to a area"),
    (BASE.replace("workspace = true", 'curve = "x < 1"'), "[map] curve: must be a number"),
    (BASE.replace("workspace = true", 'curve = "9**9**9"'), "[map] curve: column 4"),
    (BASE.replace("workspace = true", 'shape = "cirle"'), "did you mean 'circle'?"),
    (BASE + "[params]\nmass_kg = true\n", "[params] mass_kg: must be a number, got true"),
    (BASE + "[params]\nwarp = 9\n", "[params] warp: unknown key"),
    (BASE + "[params]\nmass_kg = -3.0\n", "[params]: ControlParams: mass_kg = -3.0: argument out of range"),
    (BASE + "[params]\nv_max_mm_s = 1e9\n", "v_max_mm_s = 1000000000.0"),
    (BASE + "[spring]\nshift = 2.0\n", "[spring] shift: must be a whole number in [0, 4], got 2.0"),
    (BASE + '[patient]\nkind = "hold"\n', "[patient] points: missing (required for kind 'hold')"),
    (BASE + '[patient]\nkind = "hold"\npoints = [[1, 2], [3]]\n', "[patient] points[1]: must be 2 numbers"),
    (BASE + '[patient]\nkind = "hold"\npoints = [[1000, 2]]\n', "[patient] points[0]: must lie in the workspace"),
    (BASE + '[patient]\nkind = "constant"\nlap_s = 3\n', "[patient] lap_s: does not apply to patient kind"),
    (BASE + '[patient]\nkind = "follow"\n', "'follow' follows a [map] shape"),
    (BASE + "[mode]\n", "Cannot declare"),  # a TOML error (the table twice)
    (BASE + '[[faults]]\nkind = "Nope"\nat_s = 0.5\n', "[[faults]] #1 kind: must be one of"),
    (BASE + '[[faults]]\nkind = "DriverSilent"\nat_s = 0.5\nargs = { node = 2 }\n',
     "[[faults]] #1 args.node: DriverSilent takes node_id"),
    (BASE + '[[faults]]\nkind = "DriverSilent"\nat_s = 0.5\n', "[[faults]] #1 args: DriverSilent(node_id)"),
    (BASE + '[[faults]]\nkind = "CanDrop"\nat_s = 0.5\nargs = { match = 3 }\n', "args.match: CanDrop takes"),
    (BASE + '[[faults]]\nkind = "CanDrop"\nat_s = 5.0\n', "[[faults]] #1 at_s: 5 s is after the run ends"),
    (BASE + '[[faults]]\nkind = "CanDrop"\nat_s = 0.5\nuntil_s = 0.2\n', "until_s: must be after at_s"),
    (BASE + '[[faults]]\nkind = "_FrameFault"\nat_s = 0.5\n', "[[faults]] #1 kind: must be one of"),
    (BASE + '[[faults]]\nkind = "Fault"\nat_s = 0.5\n', "[[faults]] #1 kind: must be one of"),
    (BASE + "[metrics]\nskip_s = 2.0\n", "[metrics] skip_s: must be less than duration_s"),
    ('_dir = "/"\n' + BASE, "_dir: unknown key"),
])
def test_refusals_name_the_key_and_what_is_allowed(tmp_path, text, says):
    with pytest.raises(GardInvalidArgument) as e:
        load_text(tmp_path, text)
    msg = str(e.value)
    assert msg.startswith(str(tmp_path / "s.toml") + ": ") and says in msg, msg


def test_the_sandbox_escape_in_a_scenario_runs_nothing(tmp_path):
    canary = tmp_path / "pwned"
    curve = ('[c for c in ().__class__.__base__.__subclasses__() if c.__name__==\\"catch_warnings\\"][0]()'
             f'._module.__builtins__[\\"__import__\\"](\\"os\\").system(\\"touch {canary}\\") + x')
    with pytest.raises(GardInvalidArgument, match="attribute access is not allowed"):
        load_text(tmp_path, BASE.replace("workspace = true", f'curve = "{curve}"'))
    assert not canary.exists()


# -- files named by a scenario -------------------------------------------------------

def _trace(path):
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    np.savetxt(path, np.column_stack([325 + 60 * np.cos(t), 275 + 40 * np.sin(t)]), delimiter=",",
               header="x_mm,y_mm", comments="")


def test_files_are_relative_to_the_scenario_and_confined_to_its_folder(tmp_path):
    (tmp_path / "data").mkdir()
    _trace(tmp_path / "data" / "rom.csv")
    sc = load_text(tmp_path, BASE.replace("workspace = true", 'rom = "data/rom.csv"\nres_mm = 1.0'))
    b = scenario.build(sc)
    assert b.mrm.permitted_at(325, 275) and not b.mrm.permitted_at(325, 320)
    # outside the folder tree: refused, unless allowed
    outside = tmp_path.parent / f"{tmp_path.name}-out.csv"
    _trace(outside)
    sub = tmp_path / "sub"
    sub.mkdir()
    text = BASE.replace("workspace = true", f'rom = "../{outside.name}"\nres_mm = 1.0')
    with pytest.raises(GardInvalidArgument, match=r"\[map\] rom: .* is outside the scenario's folder"):
        load_text(tmp_path, text.replace("../", "../../"), name="sub/s.toml")
    with pytest.raises(GardInvalidArgument, match="outside the scenario's folder"):
        load_text(tmp_path, BASE.replace("workspace = true", f'rom = "{outside}"'))
    assert scenario.build(load_text(tmp_path, BASE.replace("workspace = true", f'rom = "{outside}"\nres_mm = 1.0'),
                                    allow_outside=True)).mrm.permitted_at(325, 275)
    # a link inside the folder that points out of it is outside too
    (tmp_path / "link.csv").symlink_to(outside)
    with pytest.raises(GardInvalidArgument, match="outside the scenario's folder"):
        load_text(tmp_path, BASE.replace("workspace = true", 'rom = "link.csv"'))
    outside.unlink()


def test_file_contents_are_never_echoed(tmp_path):
    secret = tmp_path.parent / f"{tmp_path.name}-secret.txt"
    secret.write_text("root:x:0:0:TOP-SECRET:/root:/bin/bash\n")
    for key in ("rom", "image", "file"):
        sc = load_text(tmp_path, BASE.replace("workspace = true", f'{key} = "{secret}"'), allow_outside=True)
        with pytest.raises(GardInvalidArgument) as e:
            scenario.build(sc)
        assert "TOP-SECRET" not in str(e.value) and "root:x" not in str(e.value), str(e.value)
    secret.unlink()


def test_reads_are_bounded(tmp_path):
    for key in ("rom", "image", "file"):  # /dev/zero used to eat memory
        sc = load_text(tmp_path, BASE.replace("workspace = true", f'{key} = "/dev/zero"'), allow_outside=True)
        with pytest.raises(GardInvalidArgument, match="not a regular file"):
            scenario.build(sc)
    with pytest.raises(GardInvalidArgument, match="not a regular file"):
        scenario.load("/dev/zero")
    big = tmp_path / "big.toml"
    big.write_text(BASE + "#" * (2 << 20))
    with pytest.raises(GardInvalidArgument, match="larger than 1 MB"):
        scenario.load(big)


def test_json_scenarios_follow_the_same_schema(tmp_path):
    good = {"name": "j", "duration_s": 1, "map": {"workspace": True}, "mode": {"name": "transparent"}}
    (tmp_path / "s.json").write_text(json.dumps(good))
    assert scenario.load(tmp_path / "s.json")["name"] == "j"
    (tmp_path / "b.json").write_text(json.dumps({**good, "seed": 1.0}))
    with pytest.raises(GardInvalidArgument, match="seed: must be a whole number"):
        scenario.load(tmp_path / "b.json")
    (tmp_path / "c.json").write_text('{"name": ')
    with pytest.raises(GardInvalidArgument, match="not a valid scenario file .* line 1, column 10"):
        scenario.load(tmp_path / "c.json")


def test_unknown_fault_kinds_are_refused_by_both_runners_before_they_start():
    sc = {"name": "f", "duration_s": 1.0, "map": {"workspace": True}, "mode": {"name": "transparent"},
          "faults": [{"kind": "NoSuchFault", "at_s": 0.5}]}
    for via in ("hil", "device"):
        with pytest.raises(GardInvalidArgument, match=r"\[\[faults\]\] #1 kind: must be one of"):
            scenario.run(sc, via=via)


# -- fuzz: only the documented error comes out ----------------------------------------

VALID = scenario.load(ROOT / "scenarios" / "spring_zone_hold.toml")
VALID = {k: v for k, v in VALID.items() if not k.startswith("_")}
values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10 ** 12, 10 ** 12), st.floats(allow_nan=True),
              st.text(max_size=12)),
    lambda sub: st.one_of(st.lists(sub, max_size=4), st.dictionaries(st.text(max_size=8), sub, max_size=3)),
    max_leaves=8)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


PATHS = list(_paths(VALID))


@settings(max_examples=250)
@given(st.lists(st.tuples(st.sampled_from(PATHS), st.sampled_from(["set", "delete", "add"]), values,
                          st.text(min_size=1, max_size=10)), min_size=1, max_size=4))
def test_fuzz_mutated_scenarios_only_give_the_documented_error(edits):
    sc = json.loads(json.dumps(VALID, default=list))
    for path, how, value, new_key in edits:
        parent = sc
        for k in path[:-1]:
            parent = parent.get(k) if isinstance(parent, dict) else None
        if not isinstance(parent, dict):
            continue
        if how == "set":
            parent[path[-1]] = value
        elif how == "delete":
            parent.pop(path[-1], None)
        else:
            parent[new_key] = value
    try:
        scenario.check(sc)
    except GardInvalidArgument as e:
        assert str(e)


toml_lines = st.sampled_from(['name = "x"', "duration_s = 1.0", "[map]", "workspace = true", "[mode]",
                              'name = "transparent"', "[params]", "mass_kg = 3", "seed = 1", "[[faults]]",
                              'kind = "CanDrop"', "at_s = 0.1", "[patient]", 'kind = "hold"',
                              "points = [[1, 2]]", "x = [", "= 3", '"', "[map.extra]", "curve = 'x'"])


@settings(max_examples=400)
@given(st.one_of(st.lists(toml_lines, max_size=14).map("\n".join), st.text(max_size=200)), st.booleans())
def test_fuzz_scenario_files_only_give_the_documented_error(tmp_path_factory, text, as_json):
    p = tmp_path_factory.mktemp("sc") / ("s.json" if as_json else "s.toml")
    p.write_text(text)
    try:
        scenario.load(p)
    except GardInvalidArgument as e:
        assert str(e).startswith(str(p))


@settings(max_examples=100)
@given(st.binary(max_size=300))
def test_fuzz_scenario_bytes(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("sb") / "s.toml"
    p.write_bytes(data)
    try:
        scenario.load(p)
    except GardInvalidArgument:
        pass


def test_the_fuzz_mutations_are_not_all_refused():
    """(the fuzz above would pass vacuously if the valid base were refused)"""
    assert scenario.check(json.loads(json.dumps(VALID, default=list)))["name"] == "spring_zone_hold"
    assert os.path.exists(ROOT / "scenarios" / "spring_zone_hold.toml")
