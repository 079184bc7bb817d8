"""Box: the one space anymorph needs, with Gymnasium's attributes and methods (shape, low, high,
dtype, sample, contains, seed), so code written against gymnasium.spaces.Box reads it."""

import numpy as np


class Box:
    """A box in R^n: every element between low and high (either may be infinite)."""

    def __init__(self, low, high, shape=None, dtype=np.float32, seed=None):
        self.dtype = np.dtype(dtype)
        if shape is None:
            shape = np.broadcast(np.asarray(low), np.asarray(high)).shape
        self.shape = tuple(int(n) for n in shape)
        self.low = np.full(self.shape, low, dtype=self.dtype)
        self.high = np.full(self.shape, high, dtype=self.dtype)
        if np.any(self.low > self.high):
            raise ValueError(f"Box: low {self.low} exceeds high {self.high}")
        self.low.flags.writeable = False
        self.high.flags.writeable = False
        self._np_random = np.random.default_rng(seed)

    @property
    def np_random(self):
        return self._np_random

    def seed(self, seed=None):
        """Reseeds sample(); returns [seed] as Gymnasium does."""
        self._np_random = np.random.default_rng(seed)
        return [seed]

    def is_bounded(self, manner="both"):
        below, above = bool(np.all(np.isfinite(self.low))), bool(np.all(np.isfinite(self.high)))
        return {"both": below and above, "below": below, "above": above}[manner]

    def sample(self):
        """Uniform where both bounds are finite; Gymnasium's normal / shifted exponential where
        one or both are infinite."""
        lo, hi = self.low.astype(np.float64), self.high.astype(np.float64)
        r = self._np_random
        out = np.empty(self.shape, dtype=np.float64)
        both = np.isfinite(lo) & np.isfinite(hi)
        below = np.isfinite(lo) & ~np.isfinite(hi)
        above = ~np.isfinite(lo) & np.isfinite(hi)
        neither = ~np.isfinite(lo) & ~np.isfinite(hi)
        out[both] = r.uniform(lo[both], hi[both])
        out[below] = lo[below] + r.exponential(size=int(below.sum()))
        out[above] = hi[above] - r.exponential(size=int(above.sum()))
        out[neither] = r.normal(size=int(neither.sum()))
        return out.astype(self.dtype)

    def contains(self, x):
        """Whether x has this shape, a dtype that casts safely to ours, and lies in the box."""
        if not isinstance(x, np.ndarray):
            try:
                x = np.asarray(x, dtype=self.dtype)
            except (ValueError, TypeError):
                return False
        return bool(np.can_cast(x.dtype, self.dtype) and x.shape == self.shape
                    and np.all(x >= self.low) and np.all(x <= self.high))

    __contains__ = contains

    def __eq__(self, other):
        return (isinstance(other, Box) and self.shape == other.shape and self.dtype == other.dtype
                and np.array_equal(self.low, other.low) and np.array_equal(self.high, other.high))

    def __repr__(self):
        def bound(a):
            return str(a.flat[0]) if a.size and np.all(a == a.flat[0]) else repr(a)
        return f"Box({bound(self.low)}, {bound(self.high)}, {self.shape}, {self.dtype})"
