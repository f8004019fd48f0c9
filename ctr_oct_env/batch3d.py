"""The 3-D batch of earlier versions, now the one :class:`~ctr_oct_env.batch.BatchSimulator`
(a volume's acquisition is one image job per slice): this name is an alias for one version."""

from __future__ import annotations

from ctr_oct_env.batch import BatchSimulator

__all__ = ["BatchSimulator3D"]

BatchSimulator3D = BatchSimulator
