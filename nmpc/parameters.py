"""The layout of the planning problem's flat parameter vector ``p`` (docs/nmpc.md).

The NLPs are built once on the symbol ``p``; a step only packs a snapshot into it. ``p`` is the
concatenation, in this order, of the blocks

    x_init       (5, n_free)       the free UAVs' current states, one column per UAV
    fixed_xy     (N_p, 2 n_fixed)  the fixed UAVs' planned positions [x_1, y_1, x_2, y_2, ...], steps 1..N_p
    target_mean  (n,)              the target mean in the planning model's layout
    target_cov   (n, n)            its covariance
    meas_cov     (2, 2, n_meas)    each UAV's range/bearing noise covariance R_i (``n_meas = n_uav`` with
                                   ``measurement_noise = "localisation"``, else 0: R is then a constant)
    cov_scale    (n_l,)            the standard deviations ``sqrt(diag(target_cov))`` of the states the
                                   lifted transcription carries (``Problem.lifted_index``, else 0), in
                                   which it measures the horizon's covariances
    cost_scale   ()                the constrained solvers' objective is ``cost_scale * (J - cost_offset)``
    cost_offset  ()

each stored column-major (the order in which CasADi reshapes and its generated C code indexes).
:class:`ParameterLayout` enumerates the blocks with their offsets, sizes and shapes, packs arrays into
``p`` and unpacks it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from nmpc.uav import NX


@dataclass(frozen=True)
class ParameterBlock:
    """One block of ``p``: ``p[offset : offset + size]`` holds an array of ``shape``, column-major."""

    name: str
    offset: int
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


@dataclass(frozen=True)
class ParameterLayout:
    """Where each block sits in ``p``; the fields are the blocks in their order in ``p``."""

    x_init: ParameterBlock
    fixed_xy: ParameterBlock
    target_mean: ParameterBlock
    target_cov: ParameterBlock
    meas_cov: ParameterBlock
    cov_scale: ParameterBlock
    cost_scale: ParameterBlock
    cost_offset: ParameterBlock

    @classmethod
    def of(
        cls, n_free: int, n_fixed: int, horizon: int, n_target: int, n_meas: int = 0, n_lifted: int = 0
    ) -> ParameterLayout:
        """The layout for ``n_free`` optimised and ``n_fixed`` fixed UAVs, horizon ``N_p``, an
        ``n_target``-state planning model, ``n_meas`` measurement covariances (0 or the number of
        UAVs) and the standard deviations of the ``n_lifted`` states the lifted transcription
        carries (0 without it)."""
        n_l = n_lifted
        shapes = {
            "x_init": (NX, n_free),
            "fixed_xy": (horizon, 2 * n_fixed),
            "target_mean": (n_target,),
            "target_cov": (n_target, n_target),
            "meas_cov": (2, 2, n_meas),
            "cov_scale": (n_l,),
            "cost_scale": (),
            "cost_offset": (),
        }
        blocks, offset = [], 0
        for f in fields(cls):
            blocks.append(ParameterBlock(f.name, offset, shapes[f.name]))
            offset += blocks[-1].size
        return cls(*blocks)

    @property
    def blocks(self) -> tuple[ParameterBlock, ...]:
        """The blocks in their order in ``p``."""
        return tuple(getattr(self, f.name) for f in fields(self))

    @property
    def size(self) -> int:
        """Length of ``p``."""
        last = self.blocks[-1]
        return last.offset + last.size

    def pack(self, **values) -> np.ndarray:
        """``p`` from one array per block, by name, each of its block's shape."""
        names = [b.name for b in self.blocks]
        if sorted(values) != sorted(names):
            raise ValueError(f"pack needs exactly the blocks {names}, got {list(values)}")
        p = np.empty(self.size)
        for b in self.blocks:
            v = np.asarray(values[b.name], dtype=float)
            if v.shape != b.shape:
                raise ValueError(f"{b.name} must have shape {b.shape}, got {v.shape}")
            p[b.slice] = v.ravel(order="F")
        return p

    def unpack(self, p) -> dict[str, np.ndarray]:
        """Every block of ``p`` as an array of its shape, by name, in order."""
        p = np.asarray(p, dtype=float)
        if p.shape != (self.size,):
            raise ValueError(f"p must have shape ({self.size},), got {p.shape}")
        return {b.name: p[b.slice].reshape(b.shape, order="F") for b in self.blocks}
