"""The particle filter bank: every filter's particles in one array (paper section 4).

One filter per target. All filters live in ``state`` of shape (capacity, particles, D), with
D = 2 for the paper's random walk, x_t = x_{t-1} + ν (A = I, eq. 19), or D = 4 for the
constant-velocity option [x, y, vx, vy]. Per filter the bank keeps normalised log weights,
the time its state refers to, and the log marginal likelihood of its last update. Filters are
added into free slots (the arrays double when full) and removed by clearing the slot, so no
per-particle or per-filter Python loop runs anywhere.

Process noise, per filter with its own time step dt (filters may be at different times):
- random walk: ν ~ N(0, q² dt I), q in m/√s (a Wiener process: the per-frame noise of eq. 19
  scaled with the frame interval, so irregular batches keep the same physics);
- constant velocity: an acceleration a ~ N(0, q/dt) held over the step (q in m²/s³), so per
  axis Q = q [[dt³/4, dt²/2], [dt²/2, dt]]. Its velocity variance q·dt is that of the
  continuous white-noise-acceleration model (Stone Soup's ConstantVelocity, position variance
  q·dt³/3); drawing one normal per axis instead of two halves the cost of the bank's largest
  step, the random numbers.

Manoeuvres: people stop, turn and reverse, which a single small q follows only slowly. With
``manoeuvre_fraction`` > 0, that fraction of each filter's particles (fixed particle indices;
which ancestors fill them changes at every resampling) draws ``manoeuvre_scale`` × the noise
std, a cheap two-level mixture: the cloud keeps a few fast-turning hypotheses that take over
when the person turns, with no extra random numbers.

Storage is component-major, (D, capacity, particles), exposed as the (capacity, particles, D)
view ``state``: every arithmetic step then runs over contiguous rows of particles. When the
filters asked for form an ascending run of slots, steps work on views in place.
"""

from __future__ import annotations

import math

import numpy as np

from darkpath.fusion import kernels, stream
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.params import CONSTANT_VELOCITY, MOTION_MODELS, RANDOM_WALK

_LOG_2PI = math.log(2.0 * math.pi)
_NO_UNIFORMS = np.zeros(0)


class ParticleBank:
    """All particle filters of a tracker in one (capacity × particles × D) array.

    ``state`` is that array, a view of storage laid out component-major (D, capacity,
    particles), so every arithmetic step runs over long contiguous rows of particles rather
    than over an inner axis of length 2 or 4.
    """

    def __init__(
        self,
        n_particles: int,
        motion: str = CONSTANT_VELOCITY,
        capacity: int = 16,
        dtype: type = np.float32,
        manoeuvre_fraction: float = 0.0,
        manoeuvre_scale: float = 1.0,
        seed: int | np.random.SeedSequence | None = 0,
    ) -> None:
        if not (0.0 <= manoeuvre_fraction <= 1.0 and manoeuvre_scale >= 1.0):
            raise FusionInputError("manoeuvre_fraction must be in [0, 1], manoeuvre_scale >= 1")
        if int(n_particles) < 1:
            raise FusionInputError(f"n_particles must be >= 1, got {n_particles}")
        if motion not in MOTION_MODELS:
            raise FusionInputError(f"motion must be one of {MOTION_MODELS}, got {motion!r}")
        if int(capacity) < 1:
            raise FusionInputError(f"capacity must be >= 1, got {capacity}")
        self.n_particles = int(n_particles)
        self.motion = motion
        self.dim = 2 if motion == RANDOM_WALK else 4
        self.dtype = np.dtype(dtype)
        # Process-noise multiplier per particle index: the first manoeuvre_fraction of every
        # filter's particles get manoeuvre_scale × the noise std each step.
        self._noise_scale = np.ones(self.n_particles, dtype=self.dtype)
        self._noise_scale[: round(manoeuvre_fraction * self.n_particles)] = manoeuvre_scale
        self._scaled = bool(manoeuvre_scale != 1.0 and manoeuvre_fraction > 0)
        cap = int(capacity)
        self._s = np.zeros((self.dim, cap, self.n_particles), dtype=self.dtype)
        self.log_weight = np.full((cap, self.n_particles), self._uniform_lw, dtype=self.dtype)
        self.uniform = np.ones(cap, dtype=bool)  # weights known to be 1/P (after resampling)
        self.time = np.zeros(cap, dtype=np.float64)
        self.active = np.zeros(cap, dtype=bool)
        self.log_marginal = np.full(cap, -np.inf, dtype=np.float64)
        # Each filter's weighted moments, kept current by add / predict / update / resample
        # (the kernels write them in the same pass over the particles).
        self.mean = np.zeros((cap, 2))
        self.cov = np.zeros((cap, 2, 2))
        self.vel = np.zeros((cap, 2))
        self._active_slots = np.zeros(0, dtype=np.int64)
        # Randomness is the bank's own: numpy for the (rare) births, a compiled stream for
        # the per-step noise and resampling uniforms, both from one seed.
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        births, steps = ss.spawn(2)
        self.rng = np.random.default_rng(births)
        self.stream = stream.new_stream(steps)

    @property
    def state(self) -> np.ndarray:
        """(capacity, particles, D) view of every filter's particles."""
        return np.moveaxis(self._s, 0, -1)

    @property
    def _uniform_lw(self) -> float:
        return -math.log(self.n_particles)

    @property
    def capacity(self) -> int:
        return int(self.active.shape[0])

    @property
    def n_active(self) -> int:
        return int(np.count_nonzero(self.active))

    def slots(self) -> np.ndarray:
        """Indices of the active filters, ascending (do not modify: shared until the next
        add or remove)."""
        return self._active_slots

    @staticmethod
    def _index(slots: np.ndarray) -> slice | np.ndarray:
        """A slice when ``slots`` is an ascending run (views, no copies), else the array."""
        n = slots.shape[0]
        if n and slots[0] + n - 1 == slots[-1] and (n < 3 or np.all(np.diff(slots) == 1)):
            return slice(int(slots[0]), int(slots[-1]) + 1)
        return slots

    def _grow(self, capacity: int) -> None:
        extra = capacity - self.capacity
        pad = np.zeros((self.dim, extra, self.n_particles), dtype=self.dtype)
        self._s = np.concatenate([self._s, pad], axis=1)
        self.log_weight = np.concatenate(
            [self.log_weight,
             np.full((extra, self.n_particles), self._uniform_lw, dtype=self.dtype)]
        )
        self.uniform = np.concatenate([self.uniform, np.ones(extra, dtype=bool)])
        self.time = np.concatenate([self.time, np.zeros(extra)])
        self.active = np.concatenate([self.active, np.zeros(extra, dtype=bool)])
        self.log_marginal = np.concatenate([self.log_marginal, np.full(extra, -np.inf)])
        self.mean = np.concatenate([self.mean, np.zeros((extra, 2))])
        self.cov = np.concatenate([self.cov, np.zeros((extra, 2, 2))])
        self.vel = np.concatenate([self.vel, np.zeros((extra, 2))])

    def add(
        self,
        xy: np.ndarray,
        t: np.ndarray | float,
        pos_sigma: float | np.ndarray = 0.15,
        velocity: np.ndarray | None = None,
        vel_sigma: float | np.ndarray = 0.5,
    ) -> np.ndarray:
        """Start one filter per row of ``xy`` (k, 2): particles ~ N(xy, pos_sigma² I) and,
        for constant velocity, velocities ~ N(velocity, vel_sigma² I); the sigmas are scalars
        or one per filter. Returns the slots."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise FusionInputError(f"xy must be (k, 2), got shape {xy.shape}")
        k = xy.shape[0]
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (k,))
        if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(t))):
            raise FusionInputError("xy and t must be finite")
        ps = np.broadcast_to(np.asarray(pos_sigma, dtype=np.float64), (k,))
        vs = np.broadcast_to(np.asarray(vel_sigma, dtype=np.float64), (k,))
        if np.any(~(ps >= 0)) or np.any(~(vs >= 0)):
            raise FusionInputError("pos_sigma and vel_sigma must be finite and >= 0")
        v = None
        if self.dim == 4:
            v = np.zeros((k, 2)) if velocity is None else np.asarray(velocity, dtype=np.float64)
            if v.shape != (k, 2) or not np.all(np.isfinite(v)):
                raise FusionInputError(f"velocity must be finite (k, 2) = ({k}, 2), got {v.shape}")
        free = np.flatnonzero(~self.active)
        if free.shape[0] < k:
            self._grow(max(2 * self.capacity, self.n_active + k))
            free = np.flatnonzero(~self.active)
        slots = free[:k]
        noise = self.rng.standard_normal((self.dim, k, self.n_particles), dtype=self.dtype)
        new = np.empty_like(noise)
        new[:2] = xy.T[:, :, None] + ps[None, :, None] * noise[:2]
        if v is not None:
            new[2:] = v.T[:, :, None] + vs[None, :, None] * noise[2:]
        self._s[:, slots] = new
        self.log_weight[slots] = self._uniform_lw
        self.uniform[slots] = True
        self.time[slots] = t
        self.active[slots] = True
        self.log_marginal[slots] = -np.inf
        self._active_slots = np.flatnonzero(self.active)
        kernels.moments(self._s, self.log_weight, self.uniform, slots, self.mean, self.cov,
                        self.vel, True)
        return slots

    def remove(self, slots: np.ndarray) -> None:
        """Free the given slots (their particles are simply no longer read)."""
        self.active[np.asarray(slots, dtype=np.int64)] = False
        self._active_slots = np.flatnonzero(self.active)

    def predict(self, slots: np.ndarray, dt: np.ndarray, process_noise: float) -> None:
        """Move filters ``slots`` forward by their own ``dt`` (k,) >= 0 seconds (eq. 19)."""
        slots = np.ascontiguousarray(slots, dtype=np.int64)
        dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64), slots.shape))
        if not (dt.min(initial=0.0) >= 0 and np.isfinite(dt.max(initial=0.0))):
            raise FusionInputError("predict needs finite dt >= 0 (update's lag looks back)")
        kernels.predict(self._s, self.log_weight, self.uniform, slots, dt, float(process_noise),
                        self._noise_scale, self.stream, self.mean, self.cov, self.vel)
        self.time[slots] += dt

    def reweight(self, slots: np.ndarray, log_lik: np.ndarray) -> None:
        """Weight filters ``slots`` by a likelihood per particle, ``log_lik`` (k, P), and
        resample each systematically (one uniform each from the bank's birth stream)."""
        slots = np.ascontiguousarray(slots, dtype=np.int64)
        kernels.reweight(self._s, self.log_weight, self.uniform, slots,
                         np.ascontiguousarray(log_lik, dtype=np.float64),
                         self.rng.random(slots.shape[0]), float(self._uniform_lw),
                         self.mean, self.cov, self.vel)

    def update(
        self,
        slots: np.ndarray,
        z: np.ndarray,
        sigma: float | np.ndarray,
        lag: np.ndarray | None = None,
        resample: bool = False,
        ess_fraction: float = 1.0,
        u: np.ndarray | None = None,
    ) -> np.ndarray:
        """Weight filters ``slots`` by one measurement each, ``z`` (k, 2), with eq. 20 (noise
        σ² I, or each measurement's own covariance when ``sigma`` is a (k, 2, 2) array); a slot
        listed more than once takes its measurements one after the other (sequential Bayes).
        With ``resample``, each filter is then resampled systematically (P points (j + u)/P on
        its cumulative weights) from the weights of the same pass over its particles, with the
        uniforms ``u`` (one per row; a slot listed twice uses its last) or from the bank's
        stream; ``ess_fraction`` < 1 resamples only filters whose effective sample size fell
        below that fraction of P.

        Returns the log marginal likelihood log Σ_i w_i N(z; x_i, σ²I) per measurement (the
        log of the paper's cumulative unnormalised weight), also kept in ``log_marginal``
        (the last one, for a slot listed twice).
        """
        slots = np.ascontiguousarray(slots, dtype=np.int64)
        z = np.ascontiguousarray(z, dtype=np.float64)
        k = slots.shape[0]
        if z.shape != (k, 2):
            raise FusionInputError(f"z must be ({k}, 2), got {z.shape}")
        lag = np.zeros(k) if lag is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(lag, dtype=np.float64), (k,)))
        u = _NO_UNIFORMS if u is None else np.ascontiguousarray(u, dtype=np.float64)
        if u.shape[0] not in (0, k):
            raise FusionInputError(f"u must have one value per row ({k}), got {u.shape[0]}")
        prec, log_norm = _precisions(sigma, k)
        out = np.empty(k)
        flags = np.empty((2, k), dtype=np.bool_)
        kernels.update(self._s, self.log_weight, self.uniform, slots, z, lag, prec, log_norm,
                       out, resample, u, self.stream, float(ess_fraction),
                       flags[0], flags[1], self.mean, self.cov, self.vel)
        self.log_marginal[slots] = out
        return out


def _precisions(sigma: float | np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """½ R⁻¹ as (k, 3) rows (xx, xy, yy) and log(2π sqrt(det R)) (k,) of the measurement
    noise: σ² I for a scalar ``sigma``, else each row's (k, 2, 2) covariance."""
    if np.ndim(sigma) == 0:
        var = float(sigma) ** 2
        prec = np.zeros((k, 3))
        prec[:, 0] = prec[:, 2] = 0.5 / var
        return prec, np.full(k, _LOG_2PI + math.log(var))
    r = np.asarray(sigma, dtype=np.float64)
    if r.shape != (k, 2, 2):
        raise FusionInputError(f"measurement covariances must be ({k}, 2, 2), got {r.shape}")
    a, b, c = r[:, 0, 0], 0.5 * (r[:, 0, 1] + r[:, 1, 0]), r[:, 1, 1]
    det = a * c - b * b
    if not (np.all(a > 0) and np.all(det > 0)):
        raise FusionInputError("measurement covariances must be positive definite")
    prec = np.column_stack([c, -b, a]) * (0.5 / det)[:, None]
    return prec, _LOG_2PI + 0.5 * np.log(det)


def spread_of(cov: np.ndarray) -> np.ndarray:
    """The paper's per-filter standard deviation: sqrt(trace(Σ)/2), the RMS per-axis std."""
    return np.sqrt(np.maximum(0.5 * (cov[:, 0, 0] + cov[:, 1, 1]), 0.0))
