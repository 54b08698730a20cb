"""Time-warped multilinear slerp over a gesture's prototypes.

The contract, for parameters ``p`` in ``[0, 1]^n``:

1. Vertex weights ``w_v = prod_i (p_i if v_i == 1 else 1 - p_i)``; duration
   ``D = sum_v w_v d_v``.
2. ``N = floor(D / frame_time_s + 0.5) + 1`` output frames at the prototypes'
   frame time; frame ``k`` has phase ``u_k = k / (N - 1)``.
3. Prototype ``v`` is read at fractional frame ``u_k (T_v - 1)`` by
   shortest-path slerp between its neighbouring frames (the time warp).
4. Slerp along the first axis between vertex pairs that differ only in their
   first coordinate, with fraction ``p_0``; then along the next axis; and so
   on until one motion is left.

`Synthesizer` prepares a `PrototypeSet` once (per-step relative rotations for
the time warp, one stacked array for the fast mode) and then each call only
computes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
import scipy.sparse
from numpy.typing import NDArray

from . import quat
from .motion import Motion, PrototypeSet

__all__ = ["Synthesizer", "frame_count", "synthesize", "vertex_weights"]

Method = Literal["exact", "fast"]
Params = Sequence[float] | Mapping[str, float] | NDArray[np.float64]


def vertex_weights(params: NDArray[np.float64]) -> NDArray[np.float64]:
    """Multilinear weights of the vertices of ``{0, 1}^n``.

    Parameters
    ----------
    params : ndarray, shape (..., n)

    Returns
    -------
    ndarray, shape (..., 2**n)
        In `gesturelab.motion.vertices` order (first axis slowest); each row
        sums to 1.
    """
    p = np.asarray(params, dtype=np.float64)
    w = np.ones((*p.shape[:-1], 1))
    for i in range(p.shape[-1]):
        pi = p[..., i : i + 1, None]
        # Appending axis i as the fastest index, then flattening, keeps the
        # first axis slowest as in `vertices`.
        w = np.concatenate([w[..., :, None] * (1.0 - pi), w[..., :, None] * pi], axis=-1)
        w = w.reshape(*p.shape[:-1], -1)
    return w


def frame_count(duration_s: float, frame_time_s: float) -> int:
    """``floor(D / frame_time_s + 0.5) + 1``: frames spanning a duration."""
    return int(np.floor(duration_s / frame_time_s + 0.5)) + 1


class Synthesizer:
    """Synthesize motions from one gesture's prototypes.

    Parameters
    ----------
    prototypes : PrototypeSet

    Examples
    --------
    >>> synth = Synthesizer(prototype_set)          # doctest: +SKIP
    >>> motion = synth({"size": 0.8, "speed": 0.3})  # doctest: +SKIP
    """

    def __init__(self, prototypes: PrototypeSet) -> None:
        if not isinstance(prototypes, PrototypeSet):
            raise TypeError(f"expected a PrototypeSet, got {type(prototypes).__name__}")
        self.prototypes = prototypes
        self.frame_time_s = prototypes.frame_time_s
        self.joint_names = prototypes.joint_names
        motions = [prototypes[v] for v in prototypes.vertices]
        self._n_frames = np.array([m.n_frames for m in motions])
        self._durations_s = np.array([m.duration_s for m in motions])
        self._rotations = [m.rotations for m in motions]
        # q_{i+1} = q_i * step_i: the time warp reads q_i * step_i^a.
        self._step_rotvec = [
            quat.rotvec_from_quat(quat.multiply(quat.conjugate(rot[:-1]), rot[1:]))
            for rot in self._rotations
        ]
        # Fast mode: one array of every frame of every prototype, each aligned
        # to the first vertex at the same phase, so weighted sums stay in one
        # hemisphere.
        ref = self._rotations[0]
        stacked = []
        for rot in self._rotations:
            phase_idx = np.linspace(0.0, len(ref) - 1, len(rot))
            near = ref[np.rint(phase_idx).astype(int)]
            flip = np.where(np.sum(rot * near, axis=-1) < 0.0, -1.0, 1.0)
            stacked.append(rot * flip[..., None])
        self._stacked = np.concatenate(stacked).reshape(-1, len(self.joint_names) * 4)
        self._offsets = np.concatenate([[0], np.cumsum(self._n_frames)[:-1]])
        self._translations = (
            None
            if motions[0].root_translation_m is None
            else [m.root_translation_m for m in motions]
        )

    @property
    def axes(self) -> tuple[str, ...]:
        return self.prototypes.axes

    def weights(self, params: Params) -> NDArray[np.float64]:
        """Vertex weights, shape (2**n,), in `PrototypeSet.vertices` order."""
        return vertex_weights(self.prototypes.params_array(params))

    def duration_s(self, params: Params) -> float:
        """The time-warped duration ``sum_v w_v d_v`` in seconds."""
        return float(self.weights(params) @ self._durations_s)

    def _phases(self, params: Params) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        p = self.prototypes.params_array(params)
        w = vertex_weights(p)
        n_out = frame_count(float(w @ self._durations_s), self.frame_time_s)
        k = np.arange(n_out, dtype=np.float64)[:, None]
        denom = max(n_out - 1, 1)
        # k (T_v - 1) / (N - 1) is exact at integer frames when N == T_v.
        frac_idx = k * (self._n_frames - 1) / denom
        i0 = np.minimum(np.floor(frac_idx).astype(int), self._n_frames - 2)
        return p, w, i0, frac_idx - i0

    def __call__(self, params: Params, *, method: Method = "exact") -> Motion:
        """Synthesize the motion at `params`.

        Parameters
        ----------
        params : sequence of float or mapping of axis name to float
            In [0, 1]; a sequence is in `axes` order.
        method : {"exact", "fast"}
            ``"exact"`` follows the module contract. ``"fast"`` reads each
            prototype by normalised linear interpolation and blends all
            vertices by one normalised weighted sum (see `docs/synthesis.md`
            for its measured deviation from the exact mode).

        Returns
        -------
        Motion
        """
        if method not in ("exact", "fast"):
            raise ValueError(f"method must be 'exact' or 'fast', got {method!r}")
        p, w, i0, a = self._phases(params)
        rot = self._exact(p, i0, a) if method == "exact" else self._fast(w, i0, a)
        trans = None
        if self._translations is not None:
            trans = sum(
                w[v] * ((1 - a[:, v, None]) * tr[i0[:, v]] + a[:, v, None] * tr[i0[:, v] + 1])
                for v, tr in enumerate(self._translations)
            )
        return Motion._from_trusted(self.joint_names, rot, self.frame_time_s, trans)

    def _exact(self, p: NDArray, i0: NDArray, a: NDArray) -> NDArray[np.float64]:
        samples = np.stack(
            [
                quat.multiply(
                    rot[i0[:, v]],
                    quat.quat_from_rotvec(a[:, v, None, None] * step[i0[:, v]]),
                )
                for v, (rot, step) in enumerate(
                    zip(self._rotations, self._step_rotvec, strict=True)
                )
            ]
        )
        grid = samples.reshape((2,) * len(p) + samples.shape[1:])
        for pi in p:
            grid = quat.slerp(grid[0], grid[1], pi)
        return grid

    def _fast(self, w: NDArray, i0: NDArray, a: NDArray) -> NDArray[np.float64]:
        n_out, n_vert = i0.shape
        rows = self._offsets + i0
        cols = np.empty((n_out, n_vert, 2), dtype=np.int64)
        cols[..., 0] = rows
        cols[..., 1] = rows + 1
        coef = np.empty((n_out, n_vert, 2))
        coef[..., 1] = w * a
        coef[..., 0] = w - coef[..., 1]
        blend = scipy.sparse.csr_matrix(
            (coef.reshape(-1), cols.reshape(-1), np.arange(0, n_out * 2 * n_vert + 1, 2 * n_vert)),
            shape=(n_out, self._stacked.shape[0]),
        )
        out = (blend @ self._stacked).reshape(n_out, -1, 4)
        out /= np.sqrt(np.einsum("...i,...i->...", out, out))[..., None]
        return out


def synthesize(prototypes: PrototypeSet, params: Params, *, method: Method = "exact") -> Motion:
    """Synthesize one motion; see `Synthesizer` to make many from one set."""
    return Synthesizer(prototypes)(params, method=method)
