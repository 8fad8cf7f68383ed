"""The force magnitude trace of a run, thinned for plotting without losing its peaks."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyarrow as pa

__all__ = ["ForceTrace", "force_trace"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ForceTrace:
    """``t_s`` (M,) seconds since ``t0_ns``; ``force_n`` (M,) force magnitude |(fx, fy, fz)| in newtons.

    ``n_samples`` is the number of samples before thinning; ``topic`` the wrench topic plotted
    (None when the run has no wrench samples).
    """

    topic: str | None
    t0_ns: int
    t_s: FloatArray
    force_n: FloatArray
    n_samples: int


def force_trace(wrench: pa.Table, t0_ns: int, *, max_points: int = 2000) -> ForceTrace:
    """The force magnitude of the busiest wrench topic in ``wrench`` (rows of the wrench table).

    With more than ``max_points`` samples the trace is cut into ``max_points // 2`` equal slices
    and each keeps its lowest and highest sample (in time order), so spikes survive thinning.
    """
    if wrench.num_rows == 0:
        empty = np.zeros(0, dtype=np.float64)
        return ForceTrace(None, t0_ns, empty, empty.copy(), 0)
    topics = wrench.column("topic").to_numpy(zero_copy_only=False)
    names, counts = np.unique(topics, return_counts=True)
    topic = str(names[int(np.argmax(counts))])
    keep = topics == topic
    stamp = wrench.column("stamp_ns").to_numpy()[keep]
    fx, fy, fz = (wrench.column(c).to_numpy()[keep].astype(np.float64) for c in ("fx", "fy", "fz"))
    order = np.argsort(stamp, kind="stable")
    t_s = (stamp[order] - t0_ns).astype(np.float64) / 1e9
    force = np.sqrt(fx * fx + fy * fy + fz * fz)[order]
    n = len(t_s)
    if n > max_points >= 2:
        edges = np.linspace(0, n, max_points // 2 + 1).astype(np.int64)
        picks: list[int] = []
        for lo, hi in itertools.pairwise(edges):
            if hi <= lo:
                continue
            seg = np.nan_to_num(force[lo:hi], nan=0.0)
            picks.extend(sorted({lo + int(np.argmin(seg)), lo + int(np.argmax(seg))}))
        idx = np.asarray(picks, dtype=np.int64)
        t_s, force = t_s[idx], force[idx]
    return ForceTrace(topic, t0_ns, t_s, force, n)
