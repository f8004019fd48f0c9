"""Native vector envs of the 3-D ids: N envs stepped in one call (Gymnasium 1.x ``VectorEnv``).

``gym.make_vec("CTROCT3D-Coords-v1", num_envs=N, vectorization_mode="vector_entry_point")``
(and the same for the Goal and Image ids) builds one of these: the 2-D vector env's episode handling
(:class:`~ctr_oct_env.envs.vector.CTROCTVectorEnv`: same-step autoreset, ``reset_mask``,
Gymnasium's vector ``info`` layout) over the 3-D envs, their simulators stepped together by a
:class:`~ctr_oct_env.batch3d.BatchSimulator3D` (every slice of every env's C-scan rendered in
one parallel compiled call). Observations, rewards, ends and ``info`` equal those of N single
envs made with ``gym.make`` and the same seeds, bit for bit (``tests/test_vector.py``).
"""

from __future__ import annotations

from typing import Any

from ctr_oct_env.batch3d import BatchSimulator3D
from ctr_oct_env.envs.base3d import ConfigLike
from ctr_oct_env.envs.coords3d import Coords3DEnv, Goal3DEnv
from ctr_oct_env.envs.image3d import Image3DEnv
from ctr_oct_env.envs.vector import CTROCTVectorEnv, GoalVectorEnv


class CTROCT3DVectorEnv(CTROCTVectorEnv):
    """N 3-D envs of ``env_class`` stepped together (see the module docstring)."""

    def _make_env(self, config: ConfigLike, task: str | None) -> Any:
        if task is not None:
            raise ValueError(f"task={task!r}: the 3-D ids take no task (their joints and "
                             "tolerance are set in config)")
        return self.env_class(config=config, version=self.version)

    def _make_batch(self) -> BatchSimulator3D:
        return BatchSimulator3D([e.sim for e in self.envs])


class Coords3DVectorEnv(CTROCT3DVectorEnv):
    """``CTROCT3D-Coords-v1`` × N (see :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`)."""

    env_class = Coords3DEnv


class Goal3DVectorEnv(CTROCT3DVectorEnv):
    """``CTROCT3D-Goal-v1`` × N (see :class:`~ctr_oct_env.envs.coords3d.Goal3DEnv`)."""

    env_class = Goal3DEnv
    compute_reward = GoalVectorEnv.compute_reward  # the sub-envs' batched rule


class Image3DVectorEnv(CTROCT3DVectorEnv):
    """``CTROCT3D-Image-v1`` × N (see :class:`~ctr_oct_env.envs.image3d.Image3DEnv`)."""

    env_class = Image3DEnv
