"""The map file (.npz) that ``MotionRestrictionMap.save`` writes and ``load`` reads.

Members (each a .npy inside a zip): ``bits`` uint8 (height, ceil(width / 8)),
the rows packed LSB first; ``width`` and ``height`` integers; ``res_mm`` a
number; ``origin_mm`` two numbers. Other members are ignored, unread.

Reading is bounded before anything is allocated: only a regular file of at
most MAX_FILE_BYTES is opened; every member's .npy header
is read from the zip without its data (numpy.lib.format), its dtype and
shape are checked (no object arrays: nothing is unpickled), and the declared
cell count against :data:`pygard.core.MAX_CELLS`; only then are the arrays,
whose sizes are now known to be small, read. Every way a file can be wrong
(not a zip, truncated, corrupt, wrong members, shapes or dtypes) is a
:class:`GardInvalidArgument` naming the file and what is wrong.
"""
from __future__ import annotations

import os
import zipfile
import zlib

import numpy as np

from ..errors import GardInvalidArgument
from ..inputs import regular_file

_MEMBERS = ("bits", "width", "height", "res_mm", "origin_mm")
# The largest map file read: MAX_CELLS packed bits are 8 MB even stored
# uncompressed; a zip's directory is read whole, so its size is bounded too.
MAX_FILE_BYTES = 16 << 20
_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error,
                NotImplementedError, RuntimeError)


def write(m, target) -> None:
    """Write map ``m`` to a path or a binary file object."""
    np.savez_compressed(target, bits=np.packbits(m.to_mask(), axis=1, bitorder="little"),
                        width=m.width, height=m.height, res_mm=m.res_mm, origin_mm=np.array(m.origin_mm))


def read(path):
    """(mask (height, width) bool, res_mm, origin_mm) of a map file."""
    from ..core import check_cells

    def bad(why):
        return GardInvalidArgument(f"{path}: not a GARD map file ({why})")

    regular_file(path, "map file")
    if os.path.getsize(path) > MAX_FILE_BYTES:
        raise bad(f"larger than {MAX_FILE_BYTES >> 20} MB")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            missing = [k for k in _MEMBERS if k + ".npy" not in names]
            if missing:
                raise bad(f"missing {', '.join(missing)}")
            heads = {k: _header(z, k + ".npy", bad) for k in _MEMBERS}
            for k in ("width", "height"):
                if heads[k][0] != () or heads[k][1].kind not in "iu":
                    raise bad(f"{k} must be one integer, got {_desc(heads[k])}")
            if heads["res_mm"][0] != () or heads["res_mm"][1].kind not in "iuf":
                raise bad(f"res_mm must be one number, got {_desc(heads['res_mm'])}")
            if heads["origin_mm"][0] != (2,) or heads["origin_mm"][1].kind not in "iuf":
                raise bad(f"origin_mm must be two numbers, got {_desc(heads['origin_mm'])}")
            width = int(_array(z, "width.npy"))
            height = int(_array(z, "height.npy"))
            if width < 1 or height < 1:
                raise bad(f"size {width} x {height} cells")
            check_cells(width, height, f"{path}: the map")
            want = (height, (width + 7) // 8)
            if heads["bits"][0] != want or heads["bits"][1] != np.uint8:
                raise bad(f"bits must be uint8 {want} for {width} x {height} cells, got {_desc(heads['bits'])}")
            bits = _array(z, "bits.npy")
            res = float(_array(z, "res_mm.npy"))
            origin = tuple(float(v) for v in _array(z, "origin_mm.npy"))
    except GardInvalidArgument:
        raise
    except _READ_ERRORS as e:
        raise bad(f"{type(e).__name__}: {e}") from None
    mask = np.unpackbits(bits, axis=1, bitorder="little", count=width).astype(bool)
    return mask, res, origin


def _header(z: zipfile.ZipFile, name: str, bad):
    """(shape, dtype) of a member's .npy header, data unread."""
    with z.open(name) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise bad(f"{name}: .npy format version {version} is not supported")
    if dtype.hasobject:
        raise bad(f"{name}: object arrays are not allowed")
    return tuple(shape), dtype


def _array(z: zipfile.ZipFile, name: str) -> np.ndarray:
    with z.open(name) as f:
        return np.lib.format.read_array(f, allow_pickle=False)


def _desc(head) -> str:
    shape, dtype = head
    return f"{dtype} of shape {shape}"
