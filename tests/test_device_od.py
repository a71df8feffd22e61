"""The object dictionary's one description (firmware/od/objects.toml): every
generated file is what the generator makes of it now, its defaults are the C
library's, and a description that contradicts itself is refused by name."""
import copy
import importlib.util
import struct
import sys
import tomllib
from pathlib import Path

import canopen
import pytest

from pygard.device import od as device_od
from pygard._gard import ffi, lib
from pygard.device import EDS

ROOT = Path(__file__).resolve().parents[1]


def _gen():
    spec = importlib.util.spec_from_file_location("gen_od", ROOT / "firmware" / "od" / "gen_od.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["gen_od"] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


gen = _gen()


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def test_every_generated_file_is_what_the_description_makes():
    for path, text in gen.outputs().items():
        assert path.read_text() == text, (
            f"{path.relative_to(ROOT)} differs from firmware/od/objects.toml: run python firmware/od/gen_od.py")


def test_the_eds_defaults_are_the_c_library_defaults():
    od = canopen.import_od(str(EDS), device_od.NODE_ID)
    p = ffi.new("gard_ctrl_params_t *")
    lib.gard_ctrl_default_params(p)
    cfg = ffi.new("gard_fw_config_t *")
    assert lib.gard_fw_config_default(cfg) == 0
    params = od[0x2100]
    assert params[16].default == pytest.approx(f32(p.ievc.recovery_speed_mm_s))
    assert params[11].default == pytest.approx(f32(p.guide_k_n_per_mm))
    assert params[12].default == pytest.approx(f32(p.guide_c_n_s_per_mm))
    assert params[1].default == pytest.approx(f32(p.path_speed_mm_s))
    assert params[5].default == pytest.approx(f32(p.admittance.mass_kg))
    assert od[0x1017].default == cfg.can.own_heartbeat_ms
    assert od[0x2201][3].default == pytest.approx(f32(cfg.safety.soft_min_mm[0]))
    assert od[0x2201][6].default == pytest.approx(f32(cfg.safety.soft_max_mm[1]))


def test_pygard_names_follow_the_description():
    desc = tomllib.loads((ROOT / "firmware" / "od" / "objects.toml").read_text())
    named = {}
    for o in desc["object"]:
        if o.get("kind", "var") == "var":
            if o.get("py"):
                named[o["py"]] = (o["index"], 0)
            continue
        n = 1
        for s in o.get("sub", []):
            k = s.get("sub", n)
            if s.get("py"):
                named[s["py"]] = (o["index"], k)
            n = k + 1
    for name, (index, sub) in named.items():
        e = device_od.ENTRIES[name]
        assert (e.index, e.sub) == (index, sub), name
    assert device_od.PARAMS[15] == "recovery_speed_mm_s"


def _desc():
    return tomllib.loads((ROOT / "firmware" / "od" / "objects.toml").read_text())


def _find(desc, index):
    return next(o for o in desc["object"] if o["index"] == index)


@pytest.mark.parametrize("spoil, words", [
    (lambda d: _find(d, 0x1017).update(low=1, high=299, default=0), "outside its range"),
    (lambda d: _find(d, 0x1017).update(colour="blue"), "unknown keys"),
    (lambda d: _find(d, 0x1017).update(type="U64"), "unknown type"),
    (lambda d: _find(d, 0x1017).update(access="rwx"), "access must be"),
    (lambda d: d["object"].append(copy.deepcopy(_find(d, 0x1017))), "described twice"),
    (lambda d: _find(d, 0x2100)["sub"][0].update(default="ctrl.no_such_member"), "no_such_member"),
    (lambda d: _find(d, 0x2100)["sub"][0].update(default="__import__('os')"), "not a C default"),
    (lambda d: _find(d, 0x2100)["sub"][0].update(high="2999:1"), "no entry"),
    (lambda d: _find(d, 0x2310)["sub"][0].update(high="GARD_NO_SUCH"), "GARD_NO_SUCH"),
])
def test_a_description_that_contradicts_itself_is_refused_by_name(spoil, words):
    d = _desc()
    spoil(d)
    with pytest.raises(gen.DescriptionError) as e:
        gen.OD(d, gen.CFacts())
    assert words in str(e.value)
