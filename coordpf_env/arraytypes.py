"""The array types of coordpf's signatures (numpy's ``NDArray`` of each element type).

Every module annotates with these names, so the element type of an argument is read
from its annotation: ``FloatArray`` (float64: states, geometry, rewards),
``Float32Array`` (observations), ``IntArray`` (step counts, clipped-action counts)
and ``BoolArray`` (masks of worlds, episode flags).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Float32Array = NDArray[np.float32]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = ["BoolArray", "Float32Array", "FloatArray", "IntArray"]
