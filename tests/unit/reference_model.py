"""A slow, plainly written NumPy version of the AVDM layers, to check the compiled kernels.

Straight from the paper's equations, one array operation each; nothing clever.
"""

from __future__ import annotations

import math

import numpy as np


class ReferenceAVDM:
    def __init__(self, shape: tuple[int, int], m: int = 10, mu: float = 1.0, delay: int = 1) -> None:
        self.p = np.array([1.0 / (1.0 + math.exp(mu * i)) for i in range(1, m + 1)])
        self.delay = delay
        self.prev: np.ndarray | None = None
        self.history: list[np.ndarray] = []  # P(t-1), P(t-2), ... newest first
        self.shape = shape

    def step(self, frame: np.ndarray) -> dict[str, float]:
        img = frame.astype(np.float64)
        d_i = np.zeros(self.shape) if self.prev is None else img - self.prev
        self.prev = img
        persistence = sum((pi * h for pi, h in zip(self.p, self.history, strict=False)), np.zeros(self.shape))
        P = d_i + persistence  # eq 3
        self.history.insert(0, P)
        del self.history[max(len(self.p), self.delay) + 1 :]
        old = self.history[self.delay] if len(self.history) > self.delay else np.zeros(self.shape)
        on, off = np.maximum(P, 0), np.minimum(P, 0)  # eq 5
        on_old, off_old = np.maximum(old, 0), np.minimum(old, 0)
        # Eq 6 arms: row y and its neighbour y+1 below.
        pref = np.mean(on_old[:-1] * on[1:]) + np.mean(off_old[:-1] * off[1:])
        null = np.mean(on[:-1] * on_old[1:]) + np.mean(off[:-1] * off_old[1:])
        lo, hi = img.min(), img.max()
        binary = img >= 0.5 * (lo + hi)
        boundaries = np.count_nonzero(binary[1:] != binary[:-1]) / self.shape[1]
        g = (45 * (img[4:-2] - img[2:-4]) - 9 * (img[5:-1] - img[1:-5]) + (img[6:] - img[:-6])) / 60.0
        gp = np.maximum(g[:-1] * g[1:], 0.0)  # ON*ON + OFF*OFF
        return {
            "imin": lo,
            "imax": hi,
            "mean": img.mean(),
            "std": img.std(),
            "boundaries": boundaries,
            "pref": pref / 2.0,  # mean over the ON and the OFF detector of each pair
            "null": null / 2.0,
            "grad": gp.mean() / 2.0,
            "grad_sq": np.mean(g * g),
        }
