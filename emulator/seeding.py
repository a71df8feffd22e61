"""Named random streams derived from one seed.

Every model draws from its own numpy Generator, keyed by a stable name
(``"adc.x"``, ``"switch.y"``...).  Adding a model or changing how often one
of them draws never shifts another model's numbers, so a scenario keeps its
noise when the rig grows.
"""

from __future__ import annotations

import zlib
from typing import List

import numpy as np

__all__ = ["stream", "NormalBlock", "UniformBlock"]


def stream(seed: int, name: str) -> np.random.Generator:
    """The Generator for model ``name`` under master ``seed`` (PCG64, SeedSequence spawn key)."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    key = zlib.crc32(name.encode("utf-8"))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy=int(seed), spawn_key=(key,))))


class _Block:
    """Scalar draws served from pre-generated blocks.

    A numpy call per scalar costs about a microsecond; drawing 4096 at a
    time and handing them out as Python floats costs tens of nanoseconds.
    The sequence is identical to the generator's draws made in blocks.
    """

    __slots__ = ("_gen", "_size", "_buf", "_i")

    def __init__(self, gen: np.random.Generator, size: int = 4096):
        self._gen = gen
        self._size = size
        self._buf: List[float] = []
        self._i = 0

    def _draw(self, n: int):
        raise TypeError("use NormalBlock or UniformBlock")

    def next(self) -> float:
        i = self._i
        if i >= len(self._buf):
            self._buf = self._draw(self._size).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


class NormalBlock(_Block):
    """Standard-normal draws (``gen.standard_normal`` in blocks)."""

    __slots__ = ()

    def _draw(self, n: int):
        return self._gen.standard_normal(n)


class UniformBlock(_Block):
    """Uniform [0, 1) draws (``gen.random`` in blocks)."""

    __slots__ = ()

    def _draw(self, n: int):
        return self._gen.random(n)
