"""The windowed proof: many trajectories (per-window affine boxes) against many contacts, every window.

A trajectory of :mod:`common.traffic.reach` is one box family ``b_w + (t - g0_w) a_w`` per window
``[g0_w, g1_w]`` of :func:`common.traffic.reach.time_grid`; a contact likewise. A pair is proven
collision-free over the horizon when :func:`common.collision.collision_free` proves it in every window, each
window with its own ``t_max`` (docs/traffic.md §3). The contacts are fixed for a cycle's group of boats
(:class:`WindowedContacts`); fleet boats' plans change in it as boats are decided (:meth:`set_plan`).

Three ways to ask:

- :meth:`WindowedContacts.matrix`: the (trajectories, contacts) verdicts, every pair (threats are named
  from it);
- :meth:`WindowedContacts.rows`: one verdict per trajectory (proven against every contact), window by
  window, each window asked only for the trajectories still proven after the earlier ones (an escape course
  is only of use when it is proven against everything: a pair unproven in one window settles its row).
- :meth:`WindowedContacts.pairs`: given (trajectory, contact boxes) pairs, one verdict each (the sequential
  rechecks of many boats against the plans of boats decided before them, proven ahead in one call).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Self

import numpy as np
from numpy.typing import NDArray

from common.collision import PreparedContacts, collision_free, unproven_calls, unproven_pairs
from common.intervals import mul_out
from common.messages import MMSI_MAX

__all__ = ["DENSE_PAIRS", "NEAR_PAIRS", "ROWS_DENSE_PAIRS", "RowNames", "WindowedContacts"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IndexArray = NDArray[np.intp]

#: Below this many (trajectory x contact) pairs, one dense call over every window is cheaper than the
#: pre-filtered call per window (each of which sets up the contacts' features and grid again): measured on
#: the bench's typical cycle, a group of 4-17 boats against 3,000-10,000 contacts (up to ~100,000 pairs) is
#: proven faster dense (docs/benchmarks.md, 2026-12-20); and the spread fleet's one group of 20 boats among
#: traffic (20 x 10,020 line pairs, just above 200,000: its lines went per window, its anchors dense, so both
#: contact sides were prepared) is proven in about 2/3 of the time with every call dense (docs/benchmarks.md,
#: "the groups").
DENSE_PAIRS = 400_000
#: :meth:`WindowedContacts.rows`: a window with at most this many (distinct row x contact) pairs is proven on
#: every pair rather than through the grid (whose set-up over ~10,000 contacts costs as much as ~500,000 pairs
#: of the kernel: the spread fleet's group of 20 boats has 20 to 50 distinct escape rows a window).
ROWS_DENSE_PAIRS = 500_000

#: :meth:`WindowedContacts.matrix` on the dense contact side: from this many (trajectory x contact) pairs on,
#: only the pairs whose reach boxes meet are given to the kernel (:meth:`PreparedContacts.free_near`, the
#: same verdicts): the spread fleet's group of 20 boats meets ~0.2 % of its 200,000 line pairs, and its line
#: and anchor matrices take about half the time of the broadcast kernel (docs/benchmarks.md); below, the
#: broadcast kernel's few blocks cost less than finding the near pairs.
NEAR_PAIRS = 50_000


def n_pairs(own_a: Array, idx: IndexArray) -> int:
    """(trajectory x contact) pairs of a call on ``own_a`` (N, W, 2, 2) against the contacts ``idx``."""
    return int(own_a.shape[0]) * int(idx.size)


def _runs(a: Array, b: Array, owners: IndexArray) -> tuple[IndexArray, IndexArray]:
    """Runs of consecutive equal rows (``a[i]``, ``b[i]`` the same float bits, the same owner): the index of each
    run's first row, and each row's run number."""
    n = owners.shape[0]
    bits = np.concatenate([a.reshape(n, -1).view(np.int64), b.reshape(n, -1).view(np.int64), owners[:, None]], axis=1)
    new = np.ones(n, dtype=bool)
    new[1:] = (bits[1:] != bits[:-1]).any(axis=1)
    first = np.flatnonzero(new)
    return first, np.cumsum(new) - 1


@dataclass
class WindowedContacts:
    """Contacts per window, ``a`` and ``b`` of shape (M, W, 2, 2) (per-contact safety beyond ``safety_m``
    already in ``b``), the window lengths (rounded up: proving a window's boxes over a little more time is
    sound, over less would leave an instant unproven) and the common safety distance."""

    a: Array
    b: Array
    lengths: tuple[float, ...]
    safety_m: float
    slices: int

    def __post_init__(self) -> None:
        # The dense call rescales window w's time [0, L_w] to [0, L0] (velocities times L_w / L0, rounded
        # outward): the same set of positions under one t_max; the scale is rounded up (covers [0, L_w]).
        self.base_len = max(self.lengths)
        self.scales = np.array([np.nextafter(length / self.base_len, np.inf) for length in self.lengths])
        # The contact side of the kernel, computed once (lazily) and kept up to date column by column
        # (docs/traffic.md §3.11): every window at once on the rescaled boxes, and per window for the
        # pre-filtered calls. Columns changed by set_plan(s) since are recomputed before the next use.
        self._dense_prep: PreparedContacts | None = None
        self._window_prep: dict[int, PreparedContacts] = {}
        self._stale: dict[int, set[int]] = {}  # prepared object's key (-1: dense, w: window w) -> columns
        # Changed through set_plan(s) only: a direct write would not reach the prepared sides (and would leave
        # stale, unsound features there), so it fails loudly instead.
        self.a.flags.writeable = False
        self.b.flags.writeable = False

    def __len__(self) -> int:
        return int(self.a.shape[0])

    def set_plan(self, col: int, a: Array, b: Array) -> None:
        """Replace contact ``col``'s boxes (a fleet boat's new plan)."""
        self._write(col, a, b)
        self._changed([int(col)])

    def set_plans(self, cols: IndexArray, a: Array, b: Array) -> None:
        """:meth:`set_plan` of many columns."""
        self._write(cols, a, b)
        self._changed(np.asarray(cols, dtype=np.intp).ravel().tolist())

    def _write(self, cols: int | IndexArray, a: Array, b: Array) -> None:
        self.a.flags.writeable = self.b.flags.writeable = True
        try:
            self.a[cols] = a
            self.b[cols] = b
        finally:
            self.a.flags.writeable = self.b.flags.writeable = False

    # -- the prepared contact sides ------------------------------------------------------------------------
    def _changed(self, cols: list[int]) -> None:
        for stale in self._stale.values():
            stale.update(cols)

    def _fresh(self, key: int, prep: PreparedContacts) -> PreparedContacts:
        """``prep`` with the columns changed since its last use recomputed (from the current ``a``, ``b``)."""
        stale = self._stale[key]
        if stale:
            cols = np.array(sorted(stale), dtype=np.intp)
            stale.clear()
            if key < 0:
                prep.update(cols, self._scaled(self.a[cols]).swapaxes(0, 1), self.b[cols].swapaxes(0, 1))
            else:
                prep.update(cols, self.a[cols, key], self.b[cols, key])
        return prep

    def dense_contacts(self) -> PreparedContacts:
        """The contacts of every window, each rescaled to ``base_len`` (__post_init__): shape (W, M)."""
        if self._dense_prep is None:
            self._dense_prep = PreparedContacts(
                self._scaled(self.a).swapaxes(0, 1),
                self.b.swapaxes(0, 1),
                self.base_len,
                self.safety_m,
                slices=self.slices,
                scratch_of=self._scratch_of(),
            )
            self._stale[-1] = set()
        return self._fresh(-1, self._dense_prep)

    def window_contacts(self, w: int) -> PreparedContacts:
        """The contacts of window ``w`` over its own length: shape (M,)."""
        prep = self._window_prep.get(w)
        if prep is None:
            prep = self._window_prep[w] = PreparedContacts(
                self.a[:, w],
                self.b[:, w],
                self.lengths[w],
                self.safety_m,
                slices=self.slices,
                scratch_of=self._scratch_of(),
            )
            self._stale[w] = set()
        return self._fresh(w, prep)

    def _scratch_of(self) -> PreparedContacts | None:
        """A prepared object already made, whose kernel buffers a new one shares (the calls run one at a time)."""
        made = [*self._window_prep.values(), *([self._dense_prep] if self._dense_prep is not None else [])]
        return made[0] if made else None

    def matrix(
        self, own_a: Array, own_b: Array, cols: IndexArray | None = None, owner_cols: Sequence[int] | None = None
    ) -> BoolArray:
        """(N, len(cols)): proven in every window; ``own_a``, ``own_b`` (N, W, 2, 2).

        ``owner_cols[r]`` is the contact column of trajectory r's own boat (-1 for none): a boat is no threat to
        itself, so that entry is True.
        """
        idx = np.arange(len(self), dtype=np.intp) if cols is None else cols
        n = own_a.shape[0]
        if idx.size and n and n * idx.size <= DENSE_PAIRS:
            ok = self._dense(own_a, own_b, idx)
        else:
            ok = np.ones((n, idx.size), dtype=bool)
            windows = range(len(self.lengths))
            if idx.size and n and (all(w in self._window_prep for w in windows) or self._worth_preparing(idx)):
                # Every window on its prepared contacts, with one grid for them all (unproven_calls: the pairs
                # of each window's own call).
                calls = [(self.window_contacts(w), own_a[:, w], own_b[:, w]) for w in windows]
                for bad in unproven_calls(calls, idx):
                    ok[bad] = False
            elif idx.size and n:
                for w in windows:
                    ok[self._window(own_a[:, w], own_b[:, w], idx, w)] = False
        self._exclude(ok, idx, owner_cols)
        return ok

    def rows(
        self, own_a: Array, own_b: Array, cols: IndexArray | None = None, owner_cols: Sequence[int] | None = None
    ) -> BoolArray:
        """(N,): proven against every contact of ``cols`` in every window (:meth:`matrix` ``.all(axis=1)``)."""
        idx = np.arange(len(self), dtype=np.intp) if cols is None else cols
        n = own_a.shape[0]
        alive = np.arange(n, dtype=np.intp)
        if idx.size == 0 or n == 0:
            return np.ones(n, dtype=bool)
        if n * idx.size <= DENSE_PAIRS:
            return np.asarray(self.matrix(own_a, own_b, idx, owner_cols).all(axis=1), dtype=bool)
        owners = np.full(n, -1, dtype=np.intp) if owner_cols is None else np.asarray(owner_cols, dtype=np.intp)
        for w in range(len(self.lengths)):
            oa, ob, own = own_a[alive, w], own_b[alive, w], owners[alive]
            # A row with the boxes and the owner of the row before it has its verdict: each run of equal rows
            # is proven once (a boat's escape courses share their boxes in the windows of their common turn).
            # The kernel's margin comes from the largest magnitudes, the same over the runs' first rows.
            first, run = _runs(oa, ob, own)
            if first.size * idx.size <= ROWS_DENSE_PAIRS and (w in self._window_prep or self._worth_preparing(idx)):
                # Few rows: on the window's prepared contacts without the grid, every pair or (from NEAR_PAIRS
                # on) the pairs whose reach boxes meet (free_near; the same verdicts: the pairs the grid leaves
                # out are those tests 1 and 2 prove, and the margin of test 3 is formed from the same maxima).
                prep = self.window_contacts(w)
                free = prep.free_near if first.size * idx.size >= NEAR_PAIRS else prep.free
                bad_r, bad_c = np.nonzero(~free(oa[first], ob[first], idx))
            else:
                bad_r, bad_c = self._window(oa[first], ob[first], idx, w)
            real = idx[bad_c] != own[first][bad_r]  # a boat is no threat to itself
            failed_run = np.zeros(first.size, dtype=bool)
            failed_run[bad_r[real]] = True
            alive = alive[~failed_run[run]]
            if alive.size == 0:
                break
        out = np.zeros(n, dtype=bool)
        out[alive] = True
        return out

    # -- the kernel calls -------------------------------------------------------------------------------
    def _window(self, own_a: Array, own_b: Array, idx: IndexArray, w: int) -> tuple[IndexArray, IndexArray]:
        """The (trajectory, position in idx) pairs not proven in window w."""
        if w not in self._window_prep and not self._worth_preparing(idx):
            return unproven_pairs(
                own_a, own_b, self.a[idx, w], self.b[idx, w], self.lengths[w], self.safety_m, slices=self.slices
            )
        return self.window_contacts(w).unproven(own_a, own_b, idx)

    def _worth_preparing(self, cols: IndexArray) -> bool:
        """Whether a call on ``cols`` builds the prepared side of every column (later calls reuse it) rather than
        compute its few columns afresh: a call on a small part of the contacts (a boat's fleet neighbours)
        before any large one would otherwise pay for all of them."""
        return cols.size * 2 >= len(self)

    def _scaled(self, a: Array) -> Array:
        """Velocity boxes (..., W, 2, 2) of window w times its scale (rounded outward): see __post_init__."""
        scale = self.scales[None, :, None]
        out = np.empty_like(a)
        out[..., 0], out[..., 1] = mul_out(a[..., 0], scale, -1), mul_out(a[..., 1], scale, 1)
        return out

    def pairs(self, own_a: Array, own_b: Array, con_a: Array, con_b: Array) -> BoolArray:
        """(P,): trajectory i (``own_a[i]``, ``own_b[i]``) against contact boxes i (``con_a[i]``, ``con_b[i]``),
        all (P, W, 2, 2), proven in every window: :meth:`matrix`'s dense arithmetic pair by pair (the kernel is
        elementwise), for given pairs rather than every (trajectory, contact) one."""
        if own_a.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        res = collision_free(
            self._scaled(own_a).swapaxes(0, 1),
            own_b.swapaxes(0, 1),
            self._scaled(con_a).swapaxes(0, 1),
            con_b.swapaxes(0, 1),
            self.base_len,
            self.safety_m,
            slices=self.slices,
        )
        out: BoolArray = np.asarray(res.all(axis=0), dtype=bool)
        return out

    def _dense(self, own_a: Array, own_b: Array, idx: IndexArray) -> BoolArray:
        """(N, len(idx)): :meth:`_dense_against` the contacts ``idx``, on the prepared contact side."""
        if self._dense_prep is None and not self._worth_preparing(idx):
            return self._dense_against(own_a, own_b, self.a[idx], self.b[idx])
        prep = self.dense_contacts()
        free = prep.free_near if n_pairs(own_a, idx) >= NEAR_PAIRS else prep.free
        res = free(self._scaled(own_a).swapaxes(0, 1), own_b.swapaxes(0, 1), idx)
        out: BoolArray = np.asarray(res.all(axis=0), dtype=bool)
        return out

    def _dense_against(self, own_a: Array, own_b: Array, con_a: Array, con_b: Array) -> BoolArray:
        """(N, M): every window at once, each rescaled to ``base_len`` (__post_init__)."""
        res = collision_free(
            self._scaled(own_a).swapaxes(0, 1)[:, :, None],
            own_b.swapaxes(0, 1)[:, :, None],
            self._scaled(con_a).swapaxes(0, 1)[:, None],
            con_b.swapaxes(0, 1)[:, None],
            self.base_len,
            self.safety_m,
            slices=self.slices,
        )
        out: BoolArray = np.asarray(res.all(axis=0), dtype=bool)
        return out

    @staticmethod
    def _exclude(ok: BoolArray, idx: IndexArray, owner_cols: Sequence[int] | NDArray[np.intp] | None) -> None:
        if owner_cols is None or idx.size == 0:
            return
        owners = np.asarray(owner_cols, dtype=np.intp)
        order = np.argsort(idx, kind="stable")
        pos = np.minimum(np.searchsorted(idx[order], owners), idx.size - 1)
        hit = idx[order][pos] == owners
        ok[np.flatnonzero(hit), order[pos[hit]]] = True


@dataclass(frozen=True)
class RowNames:
    """Per row of a verdict matrix, the engine's threat names of its columns not proven, for every row at once
    (:meth:`of`): the MMSIs of row ``r`` are ``names[at[r]:at[r + 1]]``, ascending, each once."""

    names: NDArray[np.int64]
    at: NDArray[np.intp]

    @classmethod
    def of(cls, ok: NDArray[np.bool_], mmsi: NDArray[np.int64]) -> Self:
        """``ok`` (rows, columns), ``mmsi`` per column (the engine's nameable MMSIs: -1, none to name)."""
        rows, cols = ok.shape
        bad = np.flatnonzero(~ok)
        got = mmsi[bad % cols] if cols else np.zeros(0, dtype=np.int64)
        named = got >= 0
        # MMSIs lie in [1, MMSI_MAX] (the engine names only those): one integer key per (row, MMSI), sorted
        # by row then MMSI.
        key = np.sort((bad[named] // max(cols, 1)).astype(np.int64) * (MMSI_MAX + 1) + got[named])
        key = key[np.concatenate([[True], key[1:] != key[:-1]])] if key.size else key
        row_of = key // (MMSI_MAX + 1)
        at = np.searchsorted(row_of, np.arange(rows + 1)).astype(np.intp)
        return cls(key - row_of * (MMSI_MAX + 1), at)

    def row(self, r: int) -> list[int]:
        """The MMSIs of row ``r``."""
        out: list[int] = self.names[self.at[r] : self.at[r + 1]].tolist()
        return out
