"""Time-indexed tables of numpy columns: the signals and scores as the pipeline holds them.

The pipeline never needs pandas: every stage reads a signal's samples or a score's change points
as numpy arrays, and importing pandas costs more than a one-hour audit's detection, scoring and
replay together. A `Table` is the few things the stages ask of a frame (the time axis, a column
by name, a slice in time) and nothing more; `Table.to_pandas` gives the DataFrame a notebook
wants, and `safety_audit.frames` builds every result's frame from these.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # annotations only: a table never loads pandas unless asked for a frame
    import pandas as pd

__all__ = ["Table", "as_numbers", "distinct"]

_Int = TypeVar("_Int", bound=np.integer[Any])

Column = npt.NDArray[Any]
"""One column: float64, int64, bool or object (text) values, one per row."""


class Table:
    """Columns of equal length over one sorted int64 time axis [ns].

    Columns keep the order they were given in. A table is not copied when sliced: a slice's
    columns are views of its parent's, as ``DataFrame.iloc`` gives.

    Attributes:
        t_ns: Each row's time, int64, ascending. [ns]
        columns: The columns' names, in order.
    """

    __slots__ = ("_data", "columns", "t_ns")

    def __init__(
        self, t_ns: npt.ArrayLike, data: Mapping[str, npt.ArrayLike] | None = None
    ) -> None:
        """Build a table.

        Args:
            t_ns: Each row's time. [ns]
            data: Column name to its values, one per row.

        Raises:
            ValueError: A column's length is not the time axis's, or a column is not 1-d.
        """
        times = np.asarray(t_ns, dtype=np.int64)
        if times.ndim != 1:
            raise ValueError(f"a table's time axis is 1-d, not {times.ndim}-d")
        columns: dict[str, Column] = {}
        for name, values in (data or {}).items():
            column = np.asarray(values)
            if column.shape != times.shape:
                raise ValueError(
                    f"column {name!r} has shape {column.shape}, the time axis {times.shape}"
                )
            columns[str(name)] = column
        self.t_ns: npt.NDArray[np.int64] = times
        self._data = columns
        self.columns: tuple[str, ...] = tuple(columns)

    @classmethod
    def empty(cls) -> Table:
        """A table of no rows and no columns."""
        return cls(np.empty(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.t_ns)

    def __getitem__(self, name: str) -> Column:
        return self._data[name]

    def __contains__(self, name: object) -> bool:
        return name in self._data

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def __repr__(self) -> str:
        return f"Table({len(self)} rows: {', '.join(self.columns) or 'no columns'})"

    def get(self, name: str) -> Column | None:
        """The column ``name``, or None when the table has none of that name."""
        return self._data.get(name)

    def items(self) -> Iterator[tuple[str, Column]]:
        """Each column's name and values, in order."""
        return iter(self._data.items())

    def rows(self, lo: int, hi: int) -> Table:
        """Rows ``lo`` to ``hi`` (exclusive), as views."""
        out = Table.__new__(Table)
        out.t_ns = self.t_ns[lo:hi]
        out._data = {name: values[lo:hi] for name, values in self._data.items()}
        out.columns = self.columns
        return out

    def between(self, start_ns: int, stop_ns: int) -> Table:
        """The rows whose time [ns] is in [start_ns, stop_ns], as views."""
        lo = int(np.searchsorted(self.t_ns, start_ns, side="left"))
        hi = int(np.searchsorted(self.t_ns, stop_ns, side="right"))
        return self.rows(lo, hi)

    def to_pandas(self, index_name: str = "t_ns") -> pd.DataFrame:
        """The table as a new DataFrame indexed by the time axis (named ``index_name``).

        Its columns are copies, of the same dtypes: changing the frame changes no result.
        """
        import pandas as pd  # noqa: PLC0415 - pandas only where a DataFrame is asked for

        index = pd.Index(self.t_ns.copy(), dtype="int64", name=index_name)
        return pd.DataFrame(
            {
                name: pd.Series(values.copy(), index=index, dtype=values.dtype, copy=False)
                for name, values in self._data.items()
            },
            index=index,
            columns=list(self.columns),
        )


def distinct(values: npt.NDArray[_Int]) -> npt.NDArray[_Int]:
    """The distinct values of an integer array, ascending: ``np.unique(values)``.

    Without ``np.unique``'s look for a masked array, which loads ``numpy.ma`` on its first call
    (10 ms, in every audit that asks).
    """
    flat = np.sort(np.asarray(values).reshape(-1))
    if len(flat) < 2:
        return flat
    keep = np.empty(len(flat), dtype=np.bool_)
    keep[0] = True
    np.not_equal(flat[1:], flat[:-1], out=keep[1:])
    return flat[keep]


def as_numbers(values: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Values as float64, NaN where one is not a number (``pandas.to_numeric(errors="coerce")``).

    Numbers, bools and numeric ASCII text or bytes (``"1.5"``, ``" 2 "``, ``"1e3"``, ``"nan"``,
    ``"inf"``) convert; anything else (other text, None, containers) is NaN. Numeric arrays are
    converted without looking at their values one by one.
    """
    array = np.asarray(values)
    if array.dtype.kind in "biuf":
        return np.asarray(array, dtype=np.float64)
    out = np.full(array.shape, np.nan, dtype=np.float64)
    flat = out.reshape(-1)
    for i, value in enumerate(array.reshape(-1).tolist()):
        flat[i] = _number(value)
    return out


def _number(value: object) -> float:
    if isinstance(value, bool | int | float | np.number):
        try:
            return float(value)
        except (OverflowError, ValueError, TypeError):
            return float("nan")
    if isinstance(value, bytes):
        try:
            value = value.decode("ascii")
        except UnicodeDecodeError:
            return float("nan")
    if isinstance(value, str):
        text = value.strip()
        if not text or "_" in text or not text.isascii():  # float() reads "1_000" and "١"
            return float("nan")
        try:
            return float(text)
        except ValueError:
            return float("nan")
    return float("nan")
