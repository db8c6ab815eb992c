"""The per-sample DecimatingAccumulator as it was before the vectorised one (an independent reference).

Its per-sample ``append`` and cleaning are kept verbatim, so tests can check
that :class:`gesturecli.ingest.decimation.DecimatingAccumulator` gives the
same rows, counts and native-rate figures as appending sample by sample did
(``arrays`` is shared).
"""

from __future__ import annotations

import numpy as np

from gesturecli.ingest.decimation import DecimatingAccumulator


class ReferenceAccumulator(DecimatingAccumulator):
    """:class:`DecimatingAccumulator` appending and cleaning one sample at a time, as it was."""

    def __init__(self, capacity: int, head: int | None = None, factor: float = 1.5) -> None:
        super().__init__(capacity, head, factor)
        self._collect_steps = False  # while cleaning the first buffers: steps kept for the median

    def __len__(self) -> int:
        return self.seen

    def append(self, ns: int, quat) -> None:
        """Add one sample (time in ns, quaternion ``x y z w``); its place is its 1-based number."""
        self.seen += 1
        if self.native is None:
            if self.n == self.capacity:
                self._start_decimating()
            else:
                self.ns[self.n], self.quat[self.n], self.place[self.n] = ns, quat, self.seen
                self.n += 1
                return
        self._add_clean(ns, quat, self.seen)

    def _start_decimating(self) -> None:
        """Clean the raw buffers in place and set up the native-rate bookkeeping."""
        st = self.native = {"prev": None, "valid": 0, "invalid": [0, 0, ""], "repeated": [0, 0],
                            "backwards": None, "gaps": [], "stride": 1, "steps": []}
        ns, quat, place, n = self.ns[:self.n].copy(), self.quat[:self.n].copy(), self.place[:self.n].copy(), self.n
        self.n = 0
        self._collect_steps = True
        for i in range(n):
            self._add_clean(int(ns[i]), quat[i], int(place[i]))
        self._collect_steps = False
        steps = st.pop("steps")
        st["median_ns"] = float(np.median([g[1] / 1e9 for g in steps])) * 1e9 if steps else 0.0
        big = 0.9 * self.factor * st["median_ns"]
        st["gaps"] = [g for g in steps if g[1] > big]
        st["sum"] = sum(g[1] for g in steps if g[1] <= big)
        st["count"] = len(steps) - len(st["gaps"])

    def _add_clean(self, ns: int, quat, place: int) -> None:
        st = self.native
        x, y, z, w = (float(v) for v in quat)
        norm2 = x * x + y * y + z * z + w * w
        if not (norm2 == norm2 and norm2 < float("inf")) or norm2 < 1e-12:
            bad = st["invalid"]
            if not bad[0]:
                bad[1], bad[2] = place, ("NaN" if norm2 != norm2 or norm2 == float("inf") else "zero-norm")
            bad[0] += 1
            return
        prev = st["prev"]
        if prev is not None:
            step = ns - prev[0]
            if step <= 0:
                if step < 0 and st["backwards"] is None:
                    st["backwards"] = (place, ns, prev[0])
                if step == 0:
                    rep = st["repeated"]
                    if not rep[0]:
                        rep[1] = place
                    rep[0] += 1
                return
            if self._collect_steps:
                st["steps"].append((prev[0], step, prev[2]))
            elif step > 0.9 * self.factor * st["median_ns"]:
                st["gaps"].append((prev[0], step, prev[2]))
            else:
                st["sum"] += step
                st["count"] += 1
        st["prev"] = (ns, quat, place)
        j = st["valid"]
        st["valid"] += 1
        if j >= self.head and (j - self.head) % st["stride"]:
            return
        if self.n == self.capacity:  # drop every other decimated row, double the stride
            keep = np.r_[np.arange(self.head), np.arange(self.head, self.n, 2)]
            k = keep.size
            self.ns[:k], self.quat[:k], self.place[:k] = self.ns[keep], self.quat[keep], self.place[keep]
            self.n = k
            st["stride"] *= 2
            if (j - self.head) % st["stride"]:
                return
        self.ns[self.n], self.quat[self.n], self.place[self.n] = ns, quat, place
        self.n += 1
