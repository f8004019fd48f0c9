"""The 3-D servo: probing on every input, a 3 × k Ĵ, the stop rule, the guards."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.baselines.servo3d import Servo3DConfig, VisualServo3DPolicy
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


def test_broyden_is_refused_in_3d() -> None:
    with pytest.raises(ConfigError, match="broyden"):
        Servo3DConfig(broyden=True)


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
    assert isinstance(tuned, VisualServo3DPolicy)
    assert tuned.config.gain == SERVOS["servo3d-tuned"]["gain"]
    assert make_servo("servo3d", volume, gain=0.45).config.gain == 0.45
    assert not isinstance(make_servo("servo-tuned", plane), VisualServo3DPolicy)
    with pytest.raises(ValueError, match="'servo3d' reads CTROCT3D-Coords-v1 observations"):
        make_servo("servo3d", plane)
    with pytest.raises(ValueError, match="'servo-tuned' reads CTROCT-Coords-v1 observations"):
        make_servo("servo-tuned", volume)
    assert {n: resolve_policy(n).env_id for n in ("servo", "servo3d")} == {
        "servo": "CTROCT-Coords-v1", "servo3d": "CTROCT3D-Coords-v1"}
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
        "CTROCT3D-Coords-v1")
    with pytest.raises(ValueError, match=r"servo\(s\) \['servo'\] cannot run"):
        table2.run_table2(tmp_path, episodes=1, env_id="CTROCT3D-Coords-v1", servos=("servo",))
    with pytest.raises(ValueError, match="Table II runs on a Coords id"):
        table2.run_table2(tmp_path, episodes=1, env_id="CTROCT3D-Image-v1")
