"""Random numbers inside the compiled kernels: xoshiro256+ bits and ziggurat normals.

The particle steps draw one normal per particle and axis, the bank's largest cost. Drawing
them from a numpy Generator inside numba goes through a function pointer per number (about
15 ns each here) and costs a type check of the Generator on every kernel call; these inline
functions keep the generator state in registers for a whole kernel (about 5 ns per normal).

A stream is a uint64 array of 4 words (the xoshiro256 state), seeded from numpy's
SeedSequence so that a seed gives the same particles on every machine. Kernels load it into
locals with ``load``, thread the four words through ``bits``/``uniform``/``normal``, which
return the new words with the value, and ``store`` them back at the end.

Normals: Marsaglia and Tsang's ziggurat (J. Stat. Softw. 5(8), 2000) with 128 layers on the
top 32 bits of a draw; the tail beyond r = 3.4426 by Marsaglia's exponential method.
Uniforms: the top 53 bits of a draw, in [0, 1).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, uint64

_OPTS: dict[str, Any] = {"cache": True, "nogil": True, "boundscheck": False}

ZIGGURAT_R = 3.442619855899
_V = 9.91256303526217e-3
_LAYERS = 128
_TWO31 = 2147483648.0
_TWO53 = 1.0 / 9007199254740992.0


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kn, wn, fn): acceptance thresholds (int64), layer widths per unit of a 31-bit draw,
    and the density at each layer's edge."""
    kn = np.zeros(_LAYERS, dtype=np.int64)
    wn = np.zeros(_LAYERS)
    fn = np.zeros(_LAYERS)
    dn = tn = ZIGGURAT_R
    q = _V / math.exp(-0.5 * dn * dn)
    kn[0] = int(dn / q * _TWO31)
    wn[0] = q / _TWO31
    wn[-1] = dn / _TWO31
    fn[0] = 1.0
    fn[-1] = math.exp(-0.5 * dn * dn)
    for i in range(_LAYERS - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(_V / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = int(dn / tn * _TWO31)
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / _TWO31
    return kn, wn, fn


KN, WN, FN = _ziggurat_tables()


def new_stream(seed: int | np.random.SeedSequence | None) -> np.ndarray:
    """A fresh stream state (4 uint64 words, never all zero) from ``seed``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    words = ss.generate_state(4, dtype=np.uint64)
    if not words.any():
        words[0] = 1
    return words


@njit(inline="always")
def bits(s0: int, s1: int, s2: int, s3: int) -> tuple[int, int, int, int, int]:
    """One xoshiro256+ step: (64 random bits, new state words)."""
    out = s0 + s3
    t = s1 << uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t  # type: ignore[assignment]  # numba uint64 words; numpy scalars to mypy
    s3 = (s3 << uint64(45)) | (s3 >> uint64(19))  # type: ignore[assignment]
    return out, s0, s1, s2, s3


@njit(inline="always")
def uniform(s0: int, s1: int, s2: int, s3: int) -> tuple[float, int, int, int, int]:
    """A uniform in [0, 1) and the new state words."""
    b, s0, s1, s2, s3 = bits(s0, s1, s2, s3)
    return (b >> uint64(11)) * _TWO53, s0, s1, s2, s3


@njit(inline="always")
def _draw(s0: int, s1: int, s2: int, s3: int) -> tuple[int, int, int, int, int, int]:
    """A ziggurat draw: (signed 32-bit value hz, its layer iz, new state words)."""
    b, s0, s1, s2, s3 = bits(s0, s1, s2, s3)
    hz = np.int64(np.int32(np.uint32(b >> uint64(32))))
    return hz, hz & (_LAYERS - 1), s0, s1, s2, s3  # type: ignore[return-value]


@njit(inline="always")
def normal(
    s0: int, s1: int, s2: int, s3: int, kn: np.ndarray, wn: np.ndarray, fn: np.ndarray
) -> tuple[float, int, int, int, int]:
    """A standard normal and the new state words (ziggurat; kn, wn, fn = KN, WN, FN). The
    ~99 % fast path is inlined where it is used; the rest is one shared compiled function."""
    hz, iz, s0, s1, s2, s3 = _draw(s0, s1, s2, s3)
    if abs(hz) < kn[iz]:
        return hz * wn[iz], s0, s1, s2, s3
    return _normal_rest(hz, iz, s0, s1, s2, s3, kn, wn, fn)


@njit(**_OPTS)
def _normal_rest(
    hz: int, iz: int, s0: int, s1: int, s2: int, s3: int, kn: np.ndarray, wn: np.ndarray,
    fn: np.ndarray,
) -> tuple[float, int, int, int, int]:
    """The ziggurat's wedge and tail tests for a draw the fast path rejected, and redraws."""
    while True:
        f, s0, s1, s2, s3 = uniform(s0, s1, s2, s3)
        if iz == 0:
            while True:
                g, s0, s1, s2, s3 = uniform(s0, s1, s2, s3)
                x = -math.log(1.0 - f) / ZIGGURAT_R
                y = -math.log(1.0 - g)
                if y + y >= x * x:
                    break
                f, s0, s1, s2, s3 = uniform(s0, s1, s2, s3)
            return (ZIGGURAT_R + x if hz > 0 else -ZIGGURAT_R - x), s0, s1, s2, s3
        x = hz * wn[iz]
        if fn[iz] + f * (fn[iz - 1] - fn[iz]) < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        hz, iz, s0, s1, s2, s3 = _draw(s0, s1, s2, s3)
        if abs(hz) < kn[iz]:
            return hz * wn[iz], s0, s1, s2, s3


@njit(inline="always")
def load(st: np.ndarray) -> tuple[int, int, int, int]:
    return st[0], st[1], st[2], st[3]


@njit(inline="always")
def store(st: np.ndarray, s0: int, s1: int, s2: int, s3: int) -> None:
    st[0] = s0
    st[1] = s1
    st[2] = s2
    st[3] = s3


@njit(**_OPTS)
def fill_normal(st: np.ndarray, out: np.ndarray) -> None:
    """``out`` (1-D) <- standard normals from stream ``st`` (for tests and benchmarks)."""
    s0, s1, s2, s3 = load(st)
    for i in range(out.shape[0]):
        v, s0, s1, s2, s3 = normal(s0, s1, s2, s3, KN, WN, FN)
        out[i] = v
    store(st, s0, s1, s2, s3)


@njit(**_OPTS)
def fill_uniform(st: np.ndarray, out: np.ndarray) -> None:
    """``out`` (1-D) <- uniforms in [0, 1) from stream ``st``."""
    s0, s1, s2, s3 = load(st)
    for i in range(out.shape[0]):
        v, s0, s1, s2, s3 = uniform(s0, s1, s2, s3)
        out[i] = v
    store(st, s0, s1, s2, s3)
