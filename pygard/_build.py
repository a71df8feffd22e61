"""cffi build script (API mode, out-of-line): compiles c_core into pygard._gard.

Used by setuptools through ``cffi_modules`` in setup.py; no manual step.
"""
from pathlib import Path

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "c_core"

ffibuilder = FFI()
ffibuilder.cdef((Path(__file__).parent / "_bindings" / "gard_core.h").read_text())
ffibuilder.set_source(
    "pygard._gard",
    '#include "gard/gard.h"\n',
    sources=[str(p.relative_to(ROOT)) for p in sorted((CORE / "src").glob("*.c"))]
    + ["pygard/_bench.c"],
    include_dirs=[str(CORE / "include"), str(CORE / "src")],
    # Same FP rules as the firmware build: no contraction, so host results
    # match the Cortex-M4F bit for bit.
    extra_compile_args=["-std=c99", "-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno"],
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
