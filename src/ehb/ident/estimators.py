"""Least-squares estimators: batch LS, RLS and forgetting-factor RLS (eqs 15-16).

They live in :mod:`ehb.rls`, below both identification and the self-tuning GPC;
they are re-exported here so that ``from ehb.ident.estimators import RLS`` keeps
working.

:class:`StackedRecords` builds the regressors of several records for many
candidate delays (the delay search of Figure 7) from one concatenation of the
records: the same matrices as :func:`stack_records`, value for value, by
indexing instead of one small array per record and delay.
"""

from __future__ import annotations

import numpy as np

from ehb.rls import FFRLS, RLS, arx_regressors, batch_ls, stack_records

__all__ = ["FFRLS", "RLS", "StackedRecords", "arx_regressors", "batch_ls", "stack_records"]


class StackedRecords:
    """Separate records ``(u, y)`` joined once; their ARX regressors for any orders.

    Parameters
    ----------
    records : list of (ndarray, ndarray)
        The records, each ``u`` and ``y`` 1-D of equal length.

    Examples
    --------
    >>> u = np.arange(6.0); y = u ** 2
    >>> Phi, Y = StackedRecords([(u, y)]).regressors(1, 1, 0)
    >>> bool(np.array_equal(Phi, stack_records([(u, y)], 1, 1, 0)[0]))
    True
    """

    def __init__(self, records: list[tuple[np.ndarray, np.ndarray]]) -> None:
        us = [np.asarray(u, dtype=float) for u, _ in records]
        ys = [np.asarray(y, dtype=float) for _, y in records]
        for u, y in zip(us, ys, strict=True):
            if u.shape != y.shape or u.ndim != 1:
                raise ValueError("u and y must be 1-D arrays of equal length")
        self._records = records
        self._n = np.array([y.size for y in ys], dtype=np.int64)
        self._start = np.concatenate([[0], np.cumsum(self._n)[:-1]]).astype(np.int64)
        self.u = np.concatenate(us) if us else np.zeros(0)
        self.y = np.concatenate(ys) if ys else np.zeros(0)
        # the row indices per first row, and the input columns per (nb, delay): they do not
        # depend on the output, so records that differ only in it (``with_outputs``) share them
        self._rows: dict[int, np.ndarray] = {}
        self._ucols: dict[tuple[int, int, int], np.ndarray] = {}

    @property
    def records(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The records ``(u, y)``, as given."""
        return self._records

    def with_outputs(self, outputs: list[np.ndarray]) -> StackedRecords:
        """The same records with other outputs (one array per record, of its length),
        sharing the inputs and their regressor columns (the delay search of each output
        map of ``identify_pressurize`` on one set of records)."""
        ys = [np.asarray(y, dtype=float) for y in outputs]
        if [y.size for y in ys] != self._n.tolist():
            raise ValueError("with_outputs needs one output per record, of the record's length")
        other = object.__new__(StackedRecords)
        other._records = [(u, y) for (u, _), y in zip(self._records, ys, strict=True)]
        other._n, other._start, other.u = self._n, self._start, self.u
        other.y = np.concatenate(ys) if ys else np.zeros(0)
        other._rows, other._ucols = self._rows, self._ucols
        return other

    def rows(self, k0: int) -> np.ndarray:
        """Indices into the joined signals of every row ``k >= k0`` of every record."""
        k = self._rows.get(k0)
        if k is not None:
            return k
        take = self._n - k0
        if np.any(take <= 0):
            return np.zeros(0, dtype=np.int64)
        # record r contributes start_r + k0 .. start_r + n_r - 1, records in order
        first = np.repeat(self._start + k0 - np.concatenate([[0], np.cumsum(take)[:-1]]),
                          take)
        k = self._rows[k0] = first + np.arange(int(take.sum()), dtype=np.int64)
        return k

    def regressors(self, na: int, nb: int, d: int) -> tuple[np.ndarray, np.ndarray]:
        """``stack_records(records, na, nb, d)``: the same ``Phi`` and ``Y``.

        ``phi(k) = [-y(k-1) .. -y(k-na), u(k-1-d) .. u(k-nb-d)]`` per record,
        rows from the first ``k`` with a full past (``ehb.rls.arx_regressors``).
        """
        k0 = max(na, nb + d)
        if not self._records or np.any(self._n <= k0):
            return stack_records(self._records, na, nb, d)    # its error for a short record
        k = self.rows(k0)
        Phi = np.empty((k.size, na + nb))
        for i in range(1, na + 1):
            Phi[:, i - 1] = -self.y[k - i]
        ucols = self._ucols.get((nb, d, k0))
        if ucols is None:
            ucols = self._ucols[(nb, d, k0)] = np.empty((k.size, nb))
            for j in range(nb):
                ucols[:, j] = self.u[k - 1 - d - j]
        Phi[:, na:] = ucols
        return Phi, self.y[k]
