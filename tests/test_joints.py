"""Actuated joint sets: the input ↔ joint map, the Jacobian conditioning, the default's choice."""

from __future__ import annotations

import numpy as np
import pytest

from ctr_oct_env.bench import jointsets
from ctr_oct_env.config import ConfigError
from ctr_oct_env.joints import (
    INPUTS,
    PAPER_INPUTS,
    JointSet,
    JointSetConfig,
    candidate_sets,
    conditioning,
)
from ctr_oct_env.simulator import SimConfig, Simulator


def test_inputs_map_to_joints_and_back() -> None:
    js = JointSet(JointSetConfig(inputs=("alpha3", "rho23", "rho1")))
    u = np.array([0.1, 2e-4, -3e-4])
    q = js.q(u)
    assert np.allclose(q, [0.0, -3e-4, 0.0, 2e-4, 0.1, 2e-4])  # ρ2 = ρ3 move together
    assert np.allclose(js.u(q), u)


def test_overlapping_inputs_are_rejected_naming_them() -> None:
    with pytest.raises(ConfigError, match="rho3"):
        JointSetConfig(inputs=("rho23", "rho3", "alpha1"))
    with pytest.raises(ConfigError, match="inputs"):
        JointSetConfig(inputs=("alpha5",))


def test_inputs_are_named_per_tube_for_robots_of_one_to_four_tubes() -> None:
    from ctr_oct_env.joints import inputs_of, paper_inputs

    assert inputs_of(3) == INPUTS and paper_inputs(3) == PAPER_INPUTS
    assert paper_inputs(2) == ("alpha2", "rho12") and paper_inputs(4) == ("alpha4", "rho34")
    four = JointSet(JointSetConfig(inputs=paper_inputs(4)), np.zeros(8))
    np.testing.assert_array_equal(four.q([0.2, 1e-3]), [0, 0, 0, 0, 0, 1e-3, 0.2, 1e-3])
    np.testing.assert_array_equal(four.u(four.q([0.2, 1e-3])), [0.2, 1e-3])
    assert four.symbols == ("α4", "ρ")
    with pytest.raises(ValueError, match=r"inputs \['alpha4'\] move tubes this 3-tube robot"):
        JointSet(JointSetConfig(inputs=("alpha4", "rho3")), np.zeros(6))
    with pytest.raises(ValueError, match="2 to 4 tubes"):
        paper_inputs(1)
    assert all(max(max(_cols(n)) for n in s) < 4 for s in candidate_sets(2, n_tubes=2))


def _cols(name: str) -> tuple[int, ...]:
    from ctr_oct_env.joints import _COLUMNS

    return _COLUMNS[name]


def test_candidates_never_move_a_joint_twice() -> None:
    sets = candidate_sets(3)
    assert ("rho23", "rho3") not in [s[:2] for s in sets]
    assert all(not ({"rho23", "rho2"} <= set(s)) for s in sets)
    assert len(sets) == 26


def test_conditioning_is_scale_free_and_flags_rank_loss() -> None:
    jac = np.array([[1.0, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 3e3]])
    assert conditioning(jac) == pytest.approx(1.0)
    jac[:, 2] = jac[:, 0] * 5.0
    assert conditioning(jac) > 1e12


def test_default_set_is_well_conditioned_and_reaches_the_volume() -> None:
    """The default (chosen by ``ctr-oct bench jointsets``) moves the tip in three independent
    directions over its workspace; two rotations with the tubes aligned at home do not."""
    sim = Simulator(SimConfig())
    rng = np.random.default_rng(1)
    default = jointsets._one_set(sim, JointSetConfig().inputs, 8, rng)
    assert default["kappa_p90"] < 1.5 and default["solver_failures"] == 0
    assert default["reach_um"] >= jointsets.VOLUME_HALF_M * 1e6
    rotations = jointsets._one_set(sim, ("alpha1", "alpha2", "alpha3"), 4, rng)
    assert rotations["kappa_home"] > 1e6


def test_the_old_step_keys_are_read_as_the_joint_sets_for_one_version() -> None:
    from ctr_oct_env.envs import EnvConfig

    with pytest.warns(DeprecationWarning, match="joints.step"):
        old = EnvConfig(max_delta_alpha3_rad=0.1, max_delta_rho_m=2e-4)
    assert old.joints.step == (0.1, 2e-4) and old == EnvConfig(joints={"step": [0.1, 2e-4]})
    with pytest.warns(DeprecationWarning), pytest.raises(ConfigError, match="not both"):
        EnvConfig(max_delta_rho_m=2e-4, joints={"step": [0.1, 2e-4]})


def test_command_scales_clips_and_refuses_bad_actions() -> None:
    joints = JointSet(JointSetConfig(inputs=PAPER_INPUTS, step=(0.05, 1e-4)))
    np.testing.assert_array_equal(joints.command(np.array([0.1, 1e-3]), [0.5, -3.0]),
                                  [0.1 + 0.025, 1e-3 - 1e-4])  # fmt: skip
    np.testing.assert_array_equal(joints.q([0.2, 3e-4]), [0, 0, 0, 3e-4, 0.2, 3e-4])
    np.testing.assert_array_equal(joints.u(joints.q([0.2, 3e-4])), [0.2, 3e-4])
    for bad in ([0.0], [0.0, np.nan], [[0.0, 1.0, 2.0]]):
        with pytest.raises(ValueError, match=r"2 finite numbers \(Δα3, Δρ\)"):
            joints.command(np.zeros(2), bad)
    with pytest.raises(RuntimeError, match="no action scaling"):
        JointSet().command(np.zeros(3), [0.0, 0.0, 0.0])
