"""The C libraries in an engineer's own firmware: ``cmake --install`` gives the
headers, the static libraries and a CMake package (``find_package(gard)``,
targets ``gard::core`` and ``gard::fw``); tests/cmake_consumer, a small project
of its own, builds against it for the host (and runs) and for the STM32F405
(the project's cross toolchain file), and takes the sources in through
FetchContent. Each build is a fresh tree under pytest's tmp_path."""
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
CONSUMER = ROOT / "tests" / "cmake_consumer"
TOOLCHAIN = ROOT / "cmake" / "arm-none-eabi.cmake"
LINE = re.compile(r"^gard consumer: status (\w+), v_um_s (-?\d+) (-?\d+), first state (\w+)$")

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed (scripts/setup.sh)")]


def run(*argv, cwd=None):
    r = subprocess.run([str(a) for a in argv], capture_output=True, text=True, cwd=cwd)
    assert r.returncode == 0, f"{' '.join(map(str, argv))}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r.stdout


def install(tmp_path: Path, *configure) -> Path:
    """Configure the GARD sources (libraries only), build, install; the prefix."""
    build, prefix = tmp_path / "gard-build", tmp_path / "gard-install"
    run("cmake", "-S", ROOT, "-B", build, "-DGARD_BUILD_TESTS=OFF", *configure)
    run("cmake", "--build", build, "-j2", "--target", "gard_core", "gard_fw")
    run("cmake", "--install", build, "--prefix", prefix)
    return prefix


def consumer(tmp_path: Path, *configure) -> Path:
    build = tmp_path / "consumer-build"
    run("cmake", "-S", CONSUMER, "-B", build, *configure)
    out = run("cmake", "--build", build, "-j2")
    assert "warning" not in out.lower(), out
    return build / "gard_consumer"


def expected_velocity_um_s() -> tuple:
    """What the Python binding (the same C, compiled by cffi) computes for the
    consumer's inputs: a 64 mm disc map at 1 mm, default parameters,
    Transparent Mode at (32, 32), 20 ticks of 10 N along +x."""
    from pygard import ControlParams, Controller, maps

    m = maps.from_area(lambda x, y: (x - 32.0) ** 2 + (y - 32.0) ** 2 <= 30.0 ** 2, (0, 64, 0, 64), 1.0)
    ctrl = Controller(m, ControlParams())
    ctrl.set_mode("transparent", (32.0, 32.0))
    for _ in range(20):
        v, _ = ctrl.step((32.0, 32.0), (0.0, 0.0), (10.0, 0.0), 0.001)
    return tuple(int(np.float32(c) * np.float32(1000.0)) for c in v)


def check_output(text: str) -> None:
    from pygard.names import STATES

    m = LINE.match(text.strip())
    assert m, text
    status, vx, vy, state = m.groups()
    assert status == "ok" and state.lower() == STATES[0]
    assert int(vx) > 0 and int(vy) == 0                 # pushed along +x, moved along +x
    assert (int(vx), int(vy)) == expected_velocity_um_s()


def test_the_installed_package_has_headers_libraries_and_a_config(tmp_path):
    prefix = install(tmp_path, "-DCMAKE_BUILD_TYPE=Release")
    for f in ("include/gard/gard.h", "include/gard_fw/gard_fw.h", "include/gard_fw/gard_hal.h",
              "lib/libgard_core.a", "lib/libgard_fw.a", "lib/cmake/gard/gardConfig.cmake",
              "lib/cmake/gard/gardConfigVersion.cmake", "lib/cmake/gard/gardTargets.cmake"):
        assert (prefix / f).is_file(), f
    targets = (prefix / "lib/cmake/gard/gardTargets.cmake").read_text()
    assert "add_library(gard::core STATIC IMPORTED)" in targets and "add_library(gard::fw STATIC IMPORTED)" in targets
    assert str(ROOT) not in targets  # relocatable: nothing points back at the sources
    exe = consumer(tmp_path, f"-DCMAKE_PREFIX_PATH={prefix}")
    check_output(run(exe))


def test_the_consumer_takes_the_sources_in_through_fetchcontent(tmp_path):
    exe = consumer(tmp_path, "-DGARD_CONSUMER_ROUTE=fetchcontent", f"-DGARD_SOURCE_DIR={ROOT}",
                   "-DCMAKE_BUILD_TYPE=Release")
    check_output(run(exe))
    # the GARD tests are not built inside someone else's project
    assert not list((tmp_path / "consumer-build").rglob("test_core*"))


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="no arm-none-eabi-gcc (scripts/setup.sh)")
def test_the_consumer_builds_for_the_stm32f405_against_the_installed_package(tmp_path):
    prefix = install(tmp_path, f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAIN}", "-DCMAKE_BUILD_TYPE=MinSizeRel")
    assert "GARD_SYSTEM_PROCESSOR \"arm\"" in (prefix / "lib/cmake/gard/gardConfig.cmake").read_text()
    exe = consumer(tmp_path, f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAIN}", f"-DCMAKE_PREFIX_PATH={prefix}",
                   "-DCMAKE_BUILD_TYPE=MinSizeRel")
    attrs = run("arm-none-eabi-readelf", "-h", "-A", exe)
    assert re.search(r"Machine:\s+ARM", attrs)
    assert "Tag_CPU_name: \"7E-M\"" in attrs or "Tag_CPU_arch: v7E-M" in attrs, attrs
    assert "Tag_ABI_VFP_args: VFP registers" in attrs   # the hard-float ABI of the Cortex-M4F
    syms = run("arm-none-eabi-nm", exe)
    assert re.search(r" T gard_ctrl_step$", syms, re.M) and re.search(r" T gard_fw_state_name$", syms, re.M)
