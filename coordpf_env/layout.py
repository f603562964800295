"""Named layouts of the flat arrays the compiled kernels read: one offset per name.

A compiled kernel is called cheaply with a few flat float64 arrays and scalars, not
with Python objects, so a fleet's constants travel as one array. :class:`Layout`
names its slots: each part of the simulator declares its fields (a name, a size and
a meaning), the layout lays them out in order and gives each its offset, and
:meth:`Layout.pack` builds the array from values by name, checking every size. So no
offset is kept by hand, and a part that grows (a vehicle model with more
parameters) moves the parts after it instead of overwriting them. The offsets are
module constants of the kernels' module (numba compiles them in as constants).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from coordpf_env.arraytypes import FloatArray


class Field(NamedTuple):
    """A named run of ``size`` slots of a layout."""

    name: str
    size: int
    meaning: str


class Layout:
    """Fields laid out in order in one flat float64 array (or its rows, :meth:`pack_rows`).

    Args:
        name: what the array is (named in error messages).
        fields: the fields, in layout order; names unique, sizes >= 1.

    Raises:
        ValueError: a repeated name or a size below 1.
    """

    def __init__(self, name: str, fields: Sequence[Field]) -> None:
        self.name = name
        self.fields = tuple(fields)
        self.offsets: dict[str, int] = {}
        offset = 0
        for f in self.fields:
            if f.name in self.offsets:
                raise ValueError(f"{name}: field {f.name!r} declared twice")
            if f.size < 1:
                raise ValueError(f"{name}.{f.name}: size must be >= 1, got {f.size}")
            self.offsets[f.name] = offset
            offset += f.size
        #: the array's length (``pack``) or its number of rows (``pack_rows``)
        self.size = offset

    def __getitem__(self, name: str) -> int:
        """The offset of field ``name``."""
        return self.offsets[name]

    def _sizes(self, values: Mapping[str, object]) -> None:
        unknown = sorted(set(values) - set(self.offsets))
        missing = [f.name for f in self.fields if f.name not in values]
        if unknown or missing:
            raise ValueError(f"{self.name}: unknown field(s) {unknown}, missing field(s) "
                             f"{missing}; its fields are {[f.name for f in self.fields]}")

    def pack(self, values: Mapping[str, float | Sequence[float] | np.ndarray]) -> FloatArray:
        """The flat array of ``values`` (field name -> a number, or a sequence of at most
        the field's size; a shorter one is padded with zeros).

        Raises:
            ValueError: a field missing or unknown, or a value longer than its field.
        """
        self._sizes(values)
        out = np.zeros(self.size)
        for f in self.fields:
            v = np.atleast_1d(np.asarray(values[f.name], dtype=np.float64))
            if v.ndim != 1 or v.size > f.size:
                raise ValueError(f"{self.name}.{f.name}: {v.size} value(s) {v.tolist()} do not "
                                 f"fit its {f.size} slot(s) ({f.meaning})")
            start = self.offsets[f.name]
            out[start:start + v.size] = v
        return out

    def pack_rows(self, values: Mapping[str, Sequence[float] | np.ndarray], n: int) -> FloatArray:
        """The (size, n) array of per-item rows: each field one row of ``n`` values.

        Raises:
            ValueError: a field missing or unknown, a field of size > 1, or a row that
                is not ``n`` long.
        """
        self._sizes(values)
        out = np.zeros((self.size, n))
        for f in self.fields:
            v = np.asarray(values[f.name], dtype=np.float64)
            if f.size != 1 or v.shape != (n,):
                raise ValueError(f"{self.name}.{f.name}: must be one row of {n} values, got "
                                 f"shape {v.shape}")
            out[self.offsets[f.name]] = v
        return np.ascontiguousarray(out)

    def table(self) -> str:
        """Markdown table of the layout: field, offset, size, meaning."""
        rows = ["| field | offset | size | meaning |", "|---|---:|---:|---|"]
        rows += [f"| `{f.name}` | {self.offsets[f.name]} | {f.size} | {f.meaning} |"
                 for f in self.fields]
        return "\n".join(rows)
