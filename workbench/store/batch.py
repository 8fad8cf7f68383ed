"""Turn caller data (numpy arrays, sequences, Arrow tables) into an Arrow table of one store table.

The checks name the table and the column: unknown or missing columns, columns of unequal length,
values that do not fit the column type (an int64 frame index above 2**31, a fractional count) and
nulls in a column that does not allow them. Numpy dtypes are cast to the schema types (float64 ->
float32, int64 -> int32, ...). In a nullable floating-point column NaN is stored as null ("no value").
A scalar (str, int, float, bool, None) is repeated to the batch length.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, TypeAlias

import numpy as np
import pyarrow as pa

from workbench.core.errors import StoreError
from workbench.store.schemas import Column, TableSchema

__all__ = ["ColumnData", "TableData", "to_table"]

ColumnData: TypeAlias = (
    "np.ndarray[Any, np.dtype[Any]] | Sequence[object] | pa.Array | pa.ChunkedArray"
    " | str | int | float | bool | None"
)
"""One column: a 1-D numpy array, a sequence, an Arrow array, or a scalar repeated to the batch length."""
TableData: TypeAlias = "Mapping[str, ColumnData] | pa.Table | pa.RecordBatch"
"""One batch of rows: column name -> column data, or an Arrow table or record batch."""

_SCALARS = (str, bytes, int, float, bool, np.generic)
_ARROW_ERRORS = (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, OverflowError,
                 TypeError, ValueError)


def _columns_of(table: TableSchema, data: object) -> dict[str, object]:
    if isinstance(data, pa.Table | pa.RecordBatch):
        return {name: data.column(name) for name in data.column_names}
    if isinstance(data, Mapping):
        return {str(k): v for k, v in data.items()}
    msg = (f"table {table.name!r}: append takes a mapping of column name to array, a pyarrow Table or a "
           f"RecordBatch; got {type(data).__name__}")
    raise StoreError(msg)


def _is_scalar(value: object) -> bool:
    return value is None or isinstance(value, _SCALARS)


def _length(value: object) -> int:
    if isinstance(value, np.ndarray):
        return int(value.shape[0]) if value.ndim else 1
    return len(value)  # type: ignore[arg-type]


def _plain_array(value: np.ndarray[Any, np.dtype[Any]], target: pa.DataType, from_pandas: bool
                 ) -> pa.Array | None:
    """``pa.array(value, type=target, from_pandas=from_pandas)`` for a plain numpy array of exactly
    the target's integer or floating-point type holding no NaN where NaN would become null: its
    values as the one buffer of an Arrow array (a view of ``value``, or of a contiguous copy of a
    strided one). ``pa.array`` on any numpy array imports numpy.ma (about 20 ms on first use, to
    test for a masked array); ``None`` for everything else, which ``pa.array`` converts."""
    if type(value) is not np.ndarray or not value.dtype.isnative or value.dtype.kind not in _PLAIN_KINDS:
        return None
    if not (pa.types.is_integer(target) or pa.types.is_float32(target) or pa.types.is_float64(target)):
        return None
    if value.dtype != np.dtype(target.to_pandas_dtype()):
        return None
    if from_pandas and value.dtype.kind == "f" and np.isnan(value).any():
        return None
    data = np.ascontiguousarray(value)
    return pa.Array.from_buffers(target, data.shape[0], [None, pa.py_buffer(data)])


_PLAIN_KINDS = frozenset("iuf")


def _convert(table: TableSchema, col: Column, value: object, n: int) -> pa.ChunkedArray:
    target = col.type
    where = f"table {table.name!r}: column {col.name!r}"
    try:
        if _is_scalar(value):
            if isinstance(value, np.generic):
                value = value.item()
            scalar = pa.scalar(value, type=target)
            arr: pa.Array | pa.ChunkedArray = (pa.repeat(scalar, n) if value is not None
                                               else pa.nulls(n, target))
        elif isinstance(value, pa.Array | pa.ChunkedArray):
            import pyarrow.compute as pc  # 0.1-0.2 s on import: only when Arrow input needs it

            arr = value if value.type.equals(target) else pc.cast(value, target, safe=True)
            if col.nullable and pa.types.is_floating(target):
                arr = pc.if_else(pc.is_nan(arr), pa.scalar(None, type=target), arr)
        elif isinstance(value, np.ndarray):
            if value.ndim != 1:
                raise StoreError(f"{where}: expected a 1-D array; got shape {value.shape}")
            from_pandas = col.nullable and pa.types.is_floating(target)
            plain = _plain_array(value, target, from_pandas)
            if plain is not None:
                arr = plain
            elif isinstance(value, np.ma.MaskedArray):
                mask = np.ma.getmaskarray(value)
                arr = pa.array(np.ma.getdata(value), type=target, mask=mask, from_pandas=from_pandas)
            else:
                arr = pa.array(value, type=target, from_pandas=from_pandas)
        else:
            from_pandas = col.nullable and pa.types.is_floating(target)
            arr = pa.array(value, type=target, from_pandas=from_pandas)
    except StoreError:
        raise
    except _ARROW_ERRORS as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise StoreError(f"{where}: values do not fit type {target} ({first})") from err
    if isinstance(arr, pa.Array):
        arr = pa.chunked_array([arr], type=target)
    if not col.nullable and arr.null_count:
        raise StoreError(f"{where}: {arr.null_count} of {len(arr)} values are null, but the column does "
                         "not allow nulls")
    return arr


def _check_fill(table: TableSchema, name: str, arr: pa.ChunkedArray, expected: object) -> None:
    if len(arr) == 0:
        return
    same = pa.chunked_array([pa.repeat(pa.scalar(expected, type=arr.type), len(arr))], type=arr.type)
    if not arr.equals(same):  # a null or another value (no pyarrow.compute: its import costs 0.1 s)
        found = next(v for v in arr.to_pylist() if v != expected)
        msg = (f"table {table.name!r}: column {name!r} holds {found!r}, but this writer writes "
               f"{name} {expected!r}; leave the column out to have it filled")
        raise StoreError(msg)


def to_table(table: TableSchema, data: TableData, *, fill: Mapping[str, object] | None = None) -> pa.Table:
    """Validate ``data`` against ``table`` and return it as an Arrow table with exactly its schema.

    ``fill`` gives values for columns the writer knows (``run_id``, ``config_hash``): such a column
    may be left out (it is filled) or given (it must hold that value in every row).
    """
    fill = dict(fill or {})
    given = _columns_of(table, data)
    known = set(table.column_names)
    for name in given:
        if name not in known:
            raise StoreError(f"table {table.name!r}: unknown column {name!r} "
                             f"(columns: {', '.join(table.column_names)})")
    for name in table.column_names:
        if name not in given and name not in fill:
            raise StoreError(f"table {table.name!r}: missing column {name!r}")
    n: int | None = None
    first = ""
    for name, value in given.items():
        if _is_scalar(value):
            continue
        try:
            length = _length(value)
        except TypeError as err:
            raise StoreError(f"table {table.name!r}: column {name!r} is a {type(value).__name__}, not an "
                             "array or sequence") from err
        if n is None:
            n, first = length, name
        elif length != n:
            raise StoreError(f"table {table.name!r}: column {name!r} has {length} values, but column "
                             f"{first!r} has {n}")
    rows = 1 if n is None else n
    arrays = []
    for col in table.columns:
        if col.name in given:
            arr = _convert(table, col, given[col.name], rows)
            if col.name in fill:
                _check_fill(table, col.name, arr, fill[col.name])
        else:
            arr = _convert(table, col, fill[col.name], rows)
        arrays.append(arr)
    return pa.Table.from_arrays(arrays, schema=table.schema)
