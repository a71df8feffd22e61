"""pygard as a user installs it: an sdist and a wheel built from the repository
(``python -m build``, the build frontend of the Python Packaging Authority),
the wheel installed into a fresh virtual environment, used from a folder
outside the repository. The build prints no deprecation or "package would be
ignored" warning and no C compiler warning.

The wheel holds the compiled C library (``pygard/_gard.abi3.so``: c_core, the
firmware and its host port in one cffi module), the EDS and the bundled
scenarios (package data, pygard/resources.py); the new environment sees the
project's .venv only for the dependencies (numpy, canopen, ...)."""
import json
import os
import re
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow  # compiles the binding once more (about a minute)

# What setuptools, pip and gcc print when the packaging is not as it should be.
BAD = re.compile(r"deprecat|would be ignored|BuildBackendWarning|SetuptoolsWarning|"
                 r"warning: .*\[-W|^warning: (?!(build_py|install_lib): byte-compiling is disabled)",
                 re.IGNORECASE | re.MULTILINE)


def test_the_warning_pattern_catches_what_setuptools_and_gcc_print():
    assert BAD.search("BuildBackendWarning: `project.license` as a TOML table is deprecated")
    assert BAD.search("############################\n# Package would be ignored #")
    assert BAD.search("x.c:12:3: warning: implicit declaration of function 'f' [-Wimplicit-function-declaration]")
    assert BAD.search("warning: no previously-included files matching '*.o' found anywhere in distribution")
    assert not BAD.search("warning: build_py: byte-compiling is disabled, skipping.")
    assert not BAD.search("adding 'pygard/data/gard.eds'")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(build log, wheel path): sdist, then the wheel from the unpacked sdist,
    with the .venv's setuptools (no network: --no-isolation)."""
    out = tmp_path_factory.mktemp("dist")
    r = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(ROOT)],
                       capture_output=True, text=True, cwd=ROOT)
    log = r.stdout + r.stderr
    assert r.returncode == 0, log[-4000:]
    wheels = sorted(out.glob("pygard-*.whl"))
    assert len(wheels) == 1 and len(list(out.glob("pygard-*.tar.gz"))) == 1, sorted(out.iterdir())
    return log, wheels[0]


def test_the_build_prints_no_warning(built):
    log, _ = built
    bad = sorted({m.group(0) for m in BAD.finditer(log)})
    lines = [ln for ln in log.splitlines() if BAD.search(ln)]
    assert not bad, "\n".join(lines[:20])


def test_the_wheel_holds_the_emulator_under_the_projects_name(built):
    """The emulator/ folder installs as gard_emulator: no top-level package with a name
    as plain as `emulator`, which any other project could install too."""
    _, wheel = built
    tops = {n.split("/", 1)[0] for n in zipfile.ZipFile(wheel).namelist() if "/" in n}
    assert "gard_emulator" in tops and "emulator" not in tops, sorted(tops)
    assert {t for t in tops if not t.endswith((".dist-info", ".data"))} == {"pygard", "gard_emulator"}, sorted(tops)


@pytest.fixture(scope="module")
def installed(built, tmp_path_factory):
    """A fresh venv holding the wheel; the .venv's site-packages on its path
    for the dependencies only (a .pth line: the editable pygard there is not
    loaded, its own .pth is not read)."""
    _, wheel = built
    env_dir = tmp_path_factory.mktemp("venv")
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
                        str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "gard_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return env_dir


def _outside(installed, tmp_path, *argv):
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PATH"] = f"{installed / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, env=env)


USE = """
import json, pathlib, canopen, pygard
from pygard import resources
from pygard.sim import scenario
from pygard.device import EDS
root = pathlib.Path(pygard.__file__).resolve().parent
od = canopen.import_od(str(EDS), 0x10)
sc = scenario.load(resources.scenario_path("powered_circle"))
m = pygard.maps.from_area(lambda x, y: x * x + y * y < 100.0 ** 2, (-120, 120, -120, 120), 1.0)
ctrl = pygard.Controller(m, pygard.ControlParams(mass_kg=5.0))
ctrl.set_mode("transparent", (0.0, 0.0))
for _ in range(20):
    vel, status = ctrl.step((0.0, 0.0), (0.0, 0.0), (10.0, 0.0), 0.001)
import pygard._gard
import gard_emulator
rig = gard_emulator.Rig(gard_emulator.RigConfig(seed=1))
rig.run_for(1000)
print(json.dumps({"emulator": str(pathlib.Path(gard_emulator.__file__).resolve()), "rig_us": rig.now_us(),
                  "pygard": str(root), "so": str(pathlib.Path(pygard._gard.__file__).resolve()), "eds": str(EDS),
                  "objects": len(od), "heartbeat": od[0x1017].default, "scenario": sc["name"],
                  "scenarios": resources.scenario_names(), "vel": [float(v) for v in vel]}))
"""


def test_the_installed_wheel_works_outside_the_repository(installed, tmp_path):
    r = _outside(installed, tmp_path, str(installed / "bin" / "python"), "-c", USE)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    inside = str(installed.resolve())
    assert got["rig_us"] == 1000
    for key in ("pygard", "so", "eds", "emulator"):
        assert got[key].startswith(inside) and not got[key].startswith(str(ROOT)), (key, got[key])
    from pygard import resources
    import canopen

    assert got["objects"] == len(canopen.import_od(str(resources.eds_path()), 0x10))
    assert got["heartbeat"] > 0 and got["scenario"] == "powered_circle"
    assert got["vel"][0] > 0 and got["vel"][1] == 0.0  # the C core ran: a push along +x moves along +x
    assert got["scenarios"] == resources.scenario_names() and len(got["scenarios"]) >= 19


def test_the_installed_gard_command_answers_help_and_refuses_bad_input(installed, tmp_path):
    gard = str(installed / "bin" / "gard")
    r = _outside(installed, tmp_path, gard, "--help")
    assert r.returncode == 0 and "usage: gard" in r.stdout, r.stderr
    r = _outside(installed, tmp_path, gard, "sim", "no_such_file.toml")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith("gard: error:"), r.stderr
