"""Simulated OCT: probe pose, capillary fiber, fruit samples and complex-field B-scans.

``OCTImager(ImagingConfig(), probe, FiberConfig())`` renders uint8 (350, 500) B-scans of a
:class:`SceneState` (base-frame geometry of the fiber and tubes) over a per-episode sample; see
docs/imaging.md for the physics, the frames and the speed figures.
"""

from ctr_oct_env.oct.config import FiberConfig, ImagingConfig, ProbePose
from ctr_oct_env.oct.imager import SPECKLE_DB_STD, Episode, OCTImager
from ctr_oct_env.oct.sample import SAMPLE_PRESETS, LayerConfig, SampleConfig, preset_sample
from ctr_oct_env.oct.scene import SceneState, scene_from_backbone, scene_from_nodes

__all__ = [
    "SAMPLE_PRESETS",
    "SPECKLE_DB_STD",
    "Episode",
    "FiberConfig",
    "ImagingConfig",
    "LayerConfig",
    "OCTImager",
    "ProbePose",
    "SampleConfig",
    "SceneState",
    "preset_sample",
    "scene_from_backbone",
    "scene_from_nodes",
]
