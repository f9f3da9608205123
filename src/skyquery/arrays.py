"""The NumPy array types the package annotates with, one name per element type.

Every module imports these instead of spelling ``npt.NDArray[...]`` itself, so that one
name always means one element type: ``IntArray`` is int64 (ids, counts, frame indices),
``IndexArray`` is NumPy's index type ``intp`` (what ``argsort`` and ``nonzero`` return).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Float32Array = npt.NDArray[np.float32]
IntArray = npt.NDArray[np.int64]
IndexArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]
ObjectArray = npt.NDArray[np.object_]
#: An 8-bit image, H x W or H x W x 3 (OpenCV's BGR order where it has colour).
Image = npt.NDArray[np.uint8]

__all__ = [
    "BoolArray",
    "Float32Array",
    "FloatArray",
    "Image",
    "IndexArray",
    "IntArray",
    "ObjectArray",
]
