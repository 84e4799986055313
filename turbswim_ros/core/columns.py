"""A growable store of equal-length numpy columns (the logs of arrivals and Q updates).

Runs append a batch of rows per iteration for hundreds of thousands of
iterations; doubling the capacity when full keeps each append amortised O(1)
without Python lists of small arrays.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np


class ColumnStore:
    """Named columns of fixed dtypes, appended to in batches of rows."""

    def __init__(self, dtypes: Mapping[str, Any], capacity: int = 1024) -> None:
        self._dtypes = dict(dtypes)
        self._size = 0
        self._data = {name: np.empty(max(1, capacity), dtype) for name, dtype in self._dtypes.items()}

    def __len__(self) -> int:
        return self._size

    def append(self, columns: Mapping[str, np.ndarray]) -> None:
        """Append one batch; every column of the store must be given, all of one length."""
        count = len(columns[next(iter(self._dtypes))])
        if count == 0:
            return
        needed = self._size + count
        capacity = len(next(iter(self._data.values())))
        if needed > capacity:
            capacity = max(needed, 2 * capacity)
            for name, old in self._data.items():
                new = np.empty(capacity, old.dtype)
                new[:self._size] = old[:self._size]
                self._data[name] = new
        for name in self._dtypes:
            self._data[name][self._size:needed] = columns[name]
        self._size = needed

    def view(self, name: str) -> np.ndarray:
        """The filled part of one column (a view: valid until the next append)."""
        return self._data[name][:self._size]

    def arrays(self) -> dict[str, np.ndarray]:
        """Copies of every column."""
        return {name: column[:self._size].copy() for name, column in self._data.items()}
