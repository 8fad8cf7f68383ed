"""Numpy columns become the Arrow arrays ``pa.array`` makes of them, whichever way they are converted
(issue 18: plain arrays of the column's type are wrapped without ``pa.array``, which imports numpy.ma)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given
from hypothesis import strategies as st

from workbench.store.batch import _convert, _plain_array
from workbench.store.schemas import Column, TableSchema

NUMERIC = {
    "int8": pa.int8(), "int16": pa.int16(), "int32": pa.int32(), "int64": pa.int64(), "uint8": pa.uint8(),
    "uint16": pa.uint16(), "uint32": pa.uint32(), "uint64": pa.uint64(), "float32": pa.float32(),
    "float64": pa.float64(),
}


def _table(target: pa.DataType, nullable: bool) -> tuple[TableSchema, Column]:
    col = Column("v", target, "a value", None, nullable)
    return TableSchema("t", 1, "a table", "run", (col,)), col


def _via_pa_array(value: np.ndarray[Any, Any], target: pa.DataType, nullable: bool) -> pa.ChunkedArray:
    from_pandas = nullable and pa.types.is_floating(target)
    return pa.chunked_array([pa.array(value, type=target, from_pandas=from_pandas)], type=target)


def _values(draw: st.DrawFn, dtype: np.dtype[Any]) -> np.ndarray[Any, Any]:
    n = draw(st.integers(0, 40))
    raw = np.frombuffer(draw(st.binary(min_size=n * dtype.itemsize, max_size=n * dtype.itemsize)), dtype)
    return raw.copy()


@st.composite
def columns(draw: st.DrawFn) -> tuple[np.ndarray[Any, Any], pa.DataType, bool]:
    dtype = np.dtype(draw(st.sampled_from([*NUMERIC, "bool", "float16", ">i4", ">f8"])))
    target = NUMERIC[draw(st.sampled_from(sorted(NUMERIC)))] if draw(st.booleans()) \
        else NUMERIC.get(dtype.name, pa.float64())
    value = _values(draw, dtype)
    if dtype.kind == "f" and value.size and draw(st.booleans()):
        value[draw(st.integers(0, value.size - 1))] = np.nan
    step = draw(st.sampled_from([1, 2, -1]))
    return value[::step], target, draw(st.booleans())


@given(columns())
def test_a_numpy_column_becomes_what_pa_array_makes_of_it(column: tuple[Any, pa.DataType, bool]) -> None:
    value, target, nullable = column
    table, col = _table(target, nullable)
    try:
        expected = _via_pa_array(value, target, nullable)
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, OverflowError, TypeError,
            ValueError):
        assert _plain_array(value, target, nullable and pa.types.is_floating(target)) is None
        return
    if not nullable and expected.null_count:
        return  # refused either way
    got = _convert(table, col, value, len(value))
    assert got.type == expected.type
    assert got.null_count == expected.null_count
    assert [repr(v) for v in got.to_pylist()] == [repr(v) for v in expected.to_pylist()]  # NaN as NaN
    assert [c.buffers()[1].to_pybytes() for c in got.chunks] == \
        [c.buffers()[1].to_pybytes() for c in expected.chunks]


@pytest.mark.parametrize("target", sorted(NUMERIC))
def test_a_plain_array_of_the_column_type_is_wrapped_without_a_copy(target: str) -> None:
    value = np.arange(5, dtype=target)
    arr = _plain_array(value, NUMERIC[target], from_pandas=False)
    assert arr is not None
    assert arr.buffers()[1].address == value.ctypes.data  # a view of the numpy memory
    assert arr.to_pylist() == value.tolist()


def test_nan_in_a_nullable_float_column_and_other_arrays_go_through_pa_array() -> None:
    with_nan = np.array([1.0, np.nan])
    assert _plain_array(with_nan, pa.float64(), from_pandas=True) is None
    assert _plain_array(with_nan, pa.float64(), from_pandas=False) is not None  # NaN stays NaN
    assert _plain_array(np.zeros(3, np.float64), pa.float32(), from_pandas=False) is None  # a cast
    assert _plain_array(np.zeros(3, ">f8"), pa.float64(), from_pandas=False) is None  # byte order
    assert _plain_array(np.zeros(3, np.bool_), pa.bool_(), from_pandas=False) is None  # bits
    masked = np.ma.array([1.0, 2.0], mask=[False, True])
    assert _plain_array(masked, pa.float64(), from_pandas=True) is None
