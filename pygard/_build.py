"""cffi build script (API mode, out-of-line): compiles c_core into pygard._gard.

Used by setuptools through ``cffi_modules`` in setup.py; no manual step.
"""
from pathlib import Path

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "c_core"
FW = ROOT / "firmware"
BINDINGS = Path(__file__).parent / "_bindings"


def _sources(folder: Path) -> list:
    return [str(p.relative_to(ROOT)) for p in sorted(folder.glob("*.c"))]


# One module holds the core, the firmware and its host port, so a Controller
# made in Python can be attached to the firmware that runs on the emulator.
ffibuilder = FFI()
ffibuilder.cdef((BINDINGS / "gard_core.h").read_text())
ffibuilder.cdef((BINDINGS / "gard_fw.h").read_text())
ffibuilder.set_source(
    "pygard._gard",
    '#include "gard/gard.h"\n#include "gard_fw.h"\n#include "gard_host_port.h"\n#include "_bench.h"\n',
    sources=_sources(CORE / "src") + _sources(FW / "src") + _sources(FW / "port" / "host")
    + ["pygard/_bench.c"],
    include_dirs=[str(CORE / "include"), str(CORE / "src"), str(FW / "include"),
                  str(FW / "port" / "host"), str(Path(__file__).parent)],
    # Same FP rules as the firmware build: no contraction, so host results
    # match the Cortex-M4F bit for bit.
    extra_compile_args=["-std=c99", "-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno"],
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
