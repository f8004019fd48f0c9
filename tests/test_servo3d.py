"""The servo on a volume: probing on every input, a 3 × k Ĵ, the stop rule, the guards, Broyden;
one class for a plane and a volume, the volume's names kept for one version."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.baselines.servo3d import Device3D, Servo3DConfig, VisualServo3DPolicy
from ctr_oct_env.baselines.servos import VOLUME_PROBING
from ctr_oct_env.baselines.visual_servo import Device, ServoConfig, VisualServoPolicy
from ctr_oct_env.config import ConfigError


def _episode(env, servo, seed):
    obs, info = env.reset(seed=seed)
    start, done, n = True, False, 0
    while not done:
        a, _ = servo.predict(obs, episode_start=np.array([start]))
        obs, _, term, trunc, info = env.step(a)
        start, done, n = False, term or trunc, n + 1
    return info, n


def test_probes_every_input_then_reaches_the_target_in_3d() -> None:
    env = gym.make("CTROCT3D-Coords-v0")
    servo = VisualServo3DPolicy.from_env(env, gain=0.3)
    obs, _ = env.reset(seed=1000)
    moves = []
    for i in range(6):
        a, _ = servo.predict(obs, episode_start=np.array([i == 0]))
        moves.append(a)
        obs, *_ = env.step(a)
    assert np.allclose(np.abs(np.array(moves)).sum(axis=0), 1.0)  # ± 0.5 on each input
    reached = successes = 0
    for seed in range(1000, 1004):
        servo = VisualServo3DPolicy.from_env(env, gain=0.3)
        info, n = _episode(env, servo, seed)
        successes += info["is_success"]
        reached += info["reason"] == "reached" and n > 6
        assert info["reason"] in ("reached", "lost"), info["reason"]
    assert reached == 4 and successes >= 3  # success: the true error (the stop reads the track)
    jac = servo.status()["jacobian"]
    assert jac.shape == (3, 3) and np.linalg.cond(jac) < 10.0


def test_an_ill_conditioned_jacobian_stops_the_servo_with_a_reason() -> None:
    env = gym.make("CTROCT3D-Coords-v0")
    servo = VisualServo3DPolicy.from_env(env, max_condition=1.0001, max_reprobes=0)
    obs, _ = env.reset(seed=1001)
    start = True
    for _ in range(8):
        a, _ = servo.predict(obs, episode_start=np.array([start]))
        obs, *_ = env.step(a)
        start = False
    assert servo.status()["phase"] == "stopped"
    assert "ill-conditioned" in servo.status()["reason"]


def test_broyden_runs_on_the_volume_servo() -> None:
    env = gym.make("CTROCT3D-Coords-v1")
    servo = VisualServoPolicy.from_env(env, gain=0.3, broyden=True, **VOLUME_PROBING)
    obs, _ = env.reset(seed=1000)
    estimates, done, t = [], False, 0
    while not done:
        a, _ = servo.predict(obs, episode_start=np.array([t == 0]))
        if servo.status()["jacobian"] is not None:
            estimates.append(servo.status()["jacobian"].copy())
        obs, _, term, trunc, info = env.step(a)
        done, t = term or trunc, t + 1
    assert info["reason"] == "reached" and info["is_success"]
    assert estimates[0].shape == (3, 3) and not np.array_equal(estimates[0], estimates[-1])
    assert Servo3DConfig(broyden=True).broyden  # no longer refused


def test_one_servo_class_serves_a_plane_and_a_volume_and_a_vecenv_of_one() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ctr_oct_env.baselines.servos import make_servo

    plane, volume = gym.make("CTROCT-Coords-v1"), gym.make("CTROCT3D-Coords-v1")
    for env, name, m in ((plane, "servo", 2), (volume, "servo3d", 3)):
        servo = make_servo(name, env)
        assert type(servo) is VisualServoPolicy
        assert (servo.device.n_features, servo.n_actions) == (m, env.action_space.shape[0])
        a, _ = servo.predict(np.zeros(env.observation_space.shape), episode_start=np.array([1]))
        assert a.shape == env.action_space.shape
    venv = DummyVecEnv([lambda: gym.make("CTROCT3D-Coords-v1")])
    assert make_servo("servo3d", venv).device == Device.from_env(volume)
    # the volume's names, for one version: the same class and device with the volume's defaults
    old = VisualServo3DPolicy.from_env(volume, gain=0.3)
    assert isinstance(old, VisualServoPolicy) and old.config.probe_action == 0.5
    assert old.config.probe_series == 1 and old.device == make_servo("servo3d", volume).device
    u = volume.unwrapped
    assert Device3D(u.width_px, u.height_px, u.config.sim.imaging.pixel_size_um,
                    u.config.task.volume_half_um, 3) == old.device  # fmt: skip


def test_a_config_the_device_cannot_run_is_refused_naming_the_value() -> None:
    plane, volume = gym.make("CTROCT-Coords-v1"), gym.make("CTROCT3D-Coords-v1")
    with pytest.raises(ConfigError, match="probe_action None probes the paper's inputs"):
        VisualServoPolicy.from_env(volume)  # the volume's inputs are not (α3, ρ2 = ρ3)
    with pytest.raises(ConfigError, match="task 'xyz': this device's features are 'xy'"):
        VisualServoPolicy.from_env(plane, task="xyz")
    with pytest.raises(ConfigError, match="probe_action"):
        ServoConfig(probe_action=1.5)


def _linear_plant(jac: np.ndarray, servo: VisualServoPolicy, steps: int = 80) -> np.ndarray:
    """Drive a linear plant s += Ĵ a (µm) from (100, -50, 30) µm to the origin; the last s."""
    half = np.asarray(servo.device.scale)
    s, target = np.array([100.0, -50.0, 30.0]), np.zeros(3)
    for t in range(steps):
        obs = np.concatenate([s / half, target / half, np.zeros(6)])
        a, _ = servo.predict(obs, episode_start=np.array([t == 0]))
        s = s + jac @ a.astype(np.float64)
    return s


@pytest.mark.parametrize("broyden", [False, True])
def test_more_inputs_than_features_get_the_least_norm_command(broyden: bool) -> None:
    rng = np.random.default_rng(0)
    jac = rng.normal(0.0, 40.0, (3, 4))  # µm per unit action, k = 4 > m = 3
    device = Device.volume(500, 350, (6.0, 10.114), 300.0, 4)
    servo = VisualServoPolicy(ServoConfig(gain=0.5, tolerance_um=2.0, broyden=broyden,
                                          probe_action=0.2, probe_series=1), device)  # fmt: skip
    s = _linear_plant(jac, servo)
    assert servo.status()["phase"] == "done" and np.linalg.norm(s) <= 2.0
    if not broyden:  # the probing estimate of a linear plant is the plant
        np.testing.assert_allclose(servo.status()["jacobian"], jac, rtol=1e-5)
        e = np.array([5.0, 1.0, -2.0])
        command = -0.5 * servo._solve(servo.status()["jacobian"], e)
        np.testing.assert_allclose(command, -0.5 * np.linalg.pinv(jac) @ e, rtol=1e-5)
        assert np.allclose(jac @ command, -0.5 * e)  # exact in the features, least norm in a


def test_the_volume_figure_shows_a_servo_episode_to_its_end(tmp_path) -> None:
    from ctr_oct_env.baselines.showcase import servo_path_3d, write_volume_figure

    episode = servo_path_3d()
    assert episode["reason"] == "reached" and episode["path_um"].shape[1] == 3
    assert episode["stack"].ndim == 3 and len(episode["offsets_um"]) == episode["stack"].shape[0]
    png = write_volume_figure(tmp_path / "volume3d.png")
    assert png.is_file() and png.stat().st_size > 10_000


def test_one_servo_registry_builds_each_kind_for_its_ids_and_refuses_the_other() -> None:
    from ctr_oct_env.agents.loading import resolve_policy
    from ctr_oct_env.baselines.servos import SERVOS, VOLUME_SERVOS, make_servo

    plane, volume = gym.make("CTROCT-Coords-v1"), gym.make("CTROCT3D-Coords-v1")
    tuned = make_servo("servo3d-tuned", volume)
    assert tuned.n_actions == 3 and tuned.config.gain == SERVOS["servo3d-tuned"]["gain"]
    assert make_servo("servo3d", volume, gain=0.45).config.gain == 0.45
    assert make_servo("servo-tuned", plane).n_actions == 2
    for name in VOLUME_SERVOS:  # the volume's probing is the registry's, not a class default
        assert SERVOS[name].keys() >= VOLUME_PROBING.keys()
    with pytest.raises(ValueError, match="'servo3d' reads CTROCT3D-Coords-v1 observations"):
        make_servo("servo3d", plane)
    with pytest.raises(ValueError, match="'servo-tuned' reads CTROCT-Coords-v1 observations"):
        make_servo("servo-tuned", volume)
    assert {n: resolve_policy(n).env_id for n in ("servo", "servo3d")} == {
        "servo": "CTROCT-Coords-v1",
        "servo3d": "CTROCT3D-Coords-v1",
    }
    assert set(SERVOS) > VOLUME_SERVOS


def test_table2_runs_the_volume_rows_with_the_volume_servo(tmp_path) -> None:
    import json

    from ctr_oct_env.baselines import table2

    table, result = table2.run_table2(tmp_path, episodes=1, env_id="CTROCT3D-Coords-v1",
                                      progress=False)  # fmt: skip
    rows = [(row.task, row.gain, row.tolerance_um, s) for row, s, _ in result["results"]]
    assert rows == [("xyz", r.gain, r.tolerance_um, "servo3d") for r in table2.VOLUME_ROWS]
    assert table.count("| XYZ |") == len(table2.VOLUME_ROWS) and result["figures"] == []
    assert json.loads((tmp_path / "summary.json").read_text())["meta"]["env_id"] == (
        "CTROCT3D-Coords-v1"
    )
    with pytest.raises(ValueError, match=r"servo\(s\) \['servo'\] cannot run"):
        table2.run_table2(tmp_path, episodes=1, env_id="CTROCT3D-Coords-v1", servos=("servo",))
    with pytest.raises(ValueError, match="Table II runs on a Coords id"):
        table2.run_table2(tmp_path, episodes=1, env_id="CTROCT3D-Image-v1")
