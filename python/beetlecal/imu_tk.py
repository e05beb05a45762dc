"""imu_tk's accelerometer ``.calib`` files (Tedaldi, Pretto, Menegatti, ICRA 2014), read and written
so a user can compare and migrate: :func:`load_imu_tk_calib`, :func:`save_imu_tk_calib`.

imu_tk writes ``a = T K (raw - b)``: 3 lines of T (upper triangular, unit diagonal), a blank
line, 3 lines of K (diagonal), a blank line, 3 lines of b. beetlecal's model is
``raw = diag(K) (Ta a + b0) (+ K2 a^2)``, so M = diag(K) Ta = (T K)^-1 and b = K b0. imu_tk's
frame is the upper-triangular one: writing a calibration turns its frame by the rotation Q of
M^-1 = Q R (which no norm can see); K2 has no place in the file and must be zero.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .params import AccelParams

__all__ = ["load_imu_tk_calib", "save_imu_tk_calib"]

_CELLS = ([0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1])  # where S_axz, S_axy, S_ayz, S_ayx, S_azy, S_azx sit in Ta


def _blocks(path: str) -> list[np.ndarray]:
    with open(path, encoding="utf-8") as fh:
        text = fh.read(1 << 16)
    blocks, rows = [], []
    for line in text.splitlines() + [""]:
        if line.strip():
            try:
                rows.append([float(v) for v in line.split()])
            except ValueError:
                raise ValueError(
                    f"path: {path!r} line {line!r} is not numbers, expected an imu_tk .calib file"
                ) from None
        elif rows:
            blocks.append(np.array(rows, dtype=np.float64) if len({len(r) for r in rows}) == 1 else np.zeros(0))
            rows = []
    shapes = [b.shape for b in blocks]
    if shapes != [(3, 3), (3, 3), (3, 1)]:
        raise ValueError(f"path: {path!r} has blocks of shapes {shapes}, expected T (3x3), K (3x3) and b (3x1)")
    return blocks


def load_imu_tk_calib(path: Any) -> AccelParams:
    """The :class:`AccelParams` of an imu_tk accelerometer ``.calib`` file (imu_tk's
    upper-triangular frame: S_ayz = S_azy = S_azx = 0; K2 = 0).

    Examples
    --------
    >>> import os, tempfile
    >>> import beetlecal as bc
    >>> path = os.path.join(tempfile.mkdtemp(), "acc.calib")
    >>> bc.save_imu_tk_calib(bc.AccelParams([1.0, 1.0, 1.0], [0.1, 0.0, -0.1]), path)
    >>> bc.load_imu_tk_calib(path).bias.round(3)
    array([ 0.1,  0. , -0.1])
    """
    t, k, b = _blocks(os.fspath(path))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(k)) and np.all(np.isfinite(b))):
        raise ValueError(f"path: {os.fspath(path)!r} holds non-finite values, expected finite T, K and b")
    return _params_from_imu_tk(t, k, b[:, 0])


def _params_from_imu_tk(t: np.ndarray, k: np.ndarray, b: np.ndarray) -> AccelParams:
    """The AccelParams of imu_tk's ``a = T K (raw - b)`` (T, K 3x3, b (3,))."""
    m = np.linalg.inv(t @ k)  # raw = M a + b
    scale = np.diag(m).copy()
    ta = m / scale[:, None]
    return AccelParams(scale, b / scale, ta[_CELLS[0], _CELLS[1]])


def save_imu_tk_calib(params: AccelParams, path: Any) -> None:
    """Write ``params`` as an imu_tk accelerometer ``.calib`` file (in imu_tk's frame, which
    differs from beetlecal's by a rotation no norm can see). ValueError if K2 is not zero.

    Examples
    --------
    >>> import os, tempfile
    >>> import beetlecal as bc
    >>> path = os.path.join(tempfile.mkdtemp(), "acc.calib")
    >>> bc.save_imu_tk_calib(bc.AccelParams([1.0, 1.0, 1.0], [0.1, 0.0, -0.1]), path)
    >>> os.path.getsize(path) > 0
    True
    """
    if not isinstance(params, AccelParams):
        raise TypeError(f"params: got {type(params).__name__}, expected an AccelParams")
    if np.any(params.nonlinear != 0):
        raise ValueError(f"params: K2 = {params.nonlinear.tolist()}, expected 0 (imu_tk's model has no K2)")
    m = params.scale[:, None] * params.Ta
    _, r = np.linalg.qr(np.linalg.inv(m))  # Q, the frame's rotation, is dropped
    sign = np.sign(np.diag(r))
    r = sign[:, None] * r  # positive scale factors: turn Q's columns instead
    k = np.diag(np.diag(r))
    t = r / np.diag(r)[None, :]
    b = params.scale * params.bias
    text = "\n".join(" ".join(f"{v:.12g}" for v in row) for row in t) + "\n\n"
    text += "\n".join(" ".join(f"{v:.12g}" for v in row) for row in k) + "\n\n"
    text += "\n".join(f"{v:.12g}" for v in b) + "\n"
    with open(os.fspath(path), "w", encoding="utf-8") as fh:
        fh.write(text)
