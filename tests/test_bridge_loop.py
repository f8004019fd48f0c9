"""The bridge loop on 127.0.0.1: the simulated robot and imaging nodes as processes.

Bounded: a few short episodes, every wait with a timeout, ephemeral ports, and only the
processes a test started are stopped, through their own process objects (pids).
"""

from __future__ import annotations

import csv
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.baselines.servos import make_servo
from ctr_oct_env.bridge import (
    END_REASONS,
    Controller,
    ControllerConfig,
    FaultConfig,
    SimBench,
    SimBenchConfig,
)
from ctr_oct_env.bridge import protocol as P
from ctr_oct_env.cli import main
from ctr_oct_env.envs import EnvConfig

SEED = 1_000_000  # a held-out seed of ctr-oct evaluate
ROOT = Path(__file__).resolve().parents[1]


def env_episode(env_id: str, policy, seed: int, config=None) -> dict:
    """The in-process episode: tracked tips, actions, end, true final error (a volume's tips
    and target with their z)."""
    env = gym.make(env_id, config=config)
    obs, info = env.reset(seed=seed)
    tip, goal = ("tracked", "target") if env.unwrapped.volume else ("tracked_px", "target_px")
    out = {"tracked": [info[tip]], "actions": [], "target": info[goal]}
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        out["actions"].append(np.clip(np.asarray(action, dtype=np.float64), -1, 1))
        out["tracked"].append(info[tip])
        if terminated or truncated:
            return {**out, "reason": info.get("reason", "max_iterations"),
                    "error_um": info["error_um"], "steps": len(out["actions"])}  # fmt: skip


def controller(bench: SimBench, policy, env_id: str = "CTROCT-Coords-v0", **kw) -> Controller:
    return Controller(policy, env_id, EnvConfig(), bench.robot_address, bench.imaging_address,
                      **kw)  # fmt: skip


# no hold while the loop is merely slow (a loaded machine): a hold would image one B-scan more
PATIENT = ControllerConfig(measurement_timeout_ms=5000, max_silence_ms=20000)


@pytest.fixture(scope="module")
def bench():
    """A frame after every move, no faults; episode e starts as env.reset(seed=SEED + e)."""
    with SimBench(SimBenchConfig(frame_rate_hz=0, seed=SEED)) as b:
        yield b


def test_over_the_bridge_an_episode_equals_the_env_bit_for_bit(bench: SimBench) -> None:
    env = gym.make("CTROCT-Coords-v0")
    ref = env_episode("CTROCT-Coords-v0", make_servo("servo", env), SEED)
    ctl = controller(bench, make_servo("servo", env), settings=PATIENT)
    try:
        ep = ctl.run_episode(0, ref["target"])
    finally:
        ctl.close()
    report = bench.end_episode((ep.session, 0))
    tracked = [np.array([r.tracked_x_px, r.tracked_y_px]) for r in ep.records]
    actions = [np.array([r.action_alpha3, r.action_rho]) for r in ep.records[:-1]]
    assert (ep.reason, ep.iterations) == (ref["reason"], ref["steps"])
    assert np.array_equal(np.array(tracked), np.array(ref["tracked"]))
    assert np.array_equal(np.array(actions), np.array(ref["actions"]))
    assert report["robot"]["true_error_norm_um"] == pytest.approx(ref["error_um"], abs=1e-9)
    assert report["robot"]["outside_limits"] == 0 and report["imaging"]["frames"] == len(tracked)


# a plane with the volume's surface clearance, its home tip deep enough for the rule to act
CLEAR_PLANE = {"sim": {"tip_depth_fraction": 0.5}, "task": {"surface_clearance_um": 170.0}}


@pytest.mark.parametrize(
    ("env_id", "servo", "overrides"),
    [("CTROCT3D-Coords-v1", "servo3d", None), ("CTROCT-Coords-v1", "servo", CLEAR_PLANE)],
)
def test_an_episode_clear_of_the_surface_over_the_bridge_equals_the_env_bit_for_bit(
    env_id: str, servo: str, overrides: dict | None
) -> None:
    """The robot node draws the sample before the start as the env does: a C-scan bench (the
    tip's depth crosses the protocol, START and TIP carry z; the servo over the volume's three
    inputs) and a plane with the surface clearance on act on the bench as in the env."""
    from ctr_oct_env.envs.base import versioned

    env = gym.make(env_id, config=overrides)
    volume = env.unwrapped.volume
    ref = env_episode(env_id, make_servo(servo, env), SEED, overrides)
    config = versioned(EnvConfig.of_family(overrides, volume=volume), 1)
    with SimBench(SimBenchConfig(env=config, frame_rate_hz=0, seed=SEED)) as b:
        ctl = Controller(make_servo(servo, env), env_id, config, b.robot_address,
                         b.imaging_address, settings=PATIENT)  # fmt: skip
        try:
            ep = ctl.run_episode(0, ref["target"])
        finally:
            ctl.close()
        report = b.end_episode((ep.session, 0))
    tracked = [np.array([r.tracked_x_px, r.tracked_y_px, r.tracked_z_m][: 2 + volume])
               for r in ep.records]  # fmt: skip
    assert (ep.reason, ep.iterations) == (ref["reason"], ref["steps"])
    assert np.array_equal(np.array(tracked), np.array(ref["tracked"]))
    assert np.array_equal(np.array([r.action for r in ep.records[:-1]]), np.array(ref["actions"]))
    assert report["robot"]["true_error_norm_um"] == pytest.approx(ref["error_um"], abs=1e-9)


def test_malformed_and_foreign_datagrams_are_counted_and_the_nodes_go_on(bench: SimBench) -> None:
    before = bench.stats()
    tip = P.encode(P.Tip(1, 2, 3.0, 4.0, 0.5), 1, 2, 3, 4)
    junk = [b"hello", os.urandom(64), b"CTRB" + bytes([0]) + os.urandom(60),  # an old version
            tip[:-1] + bytes([tip[-1] ^ 1]),  # a bad checksum
            tip]  # well formed, but not a message for either node
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for addr in (bench.robot_address, bench.imaging_address):
            for data in junk:
                raw.sendto(data, addr)
    env = gym.make("CTROCT-Coords-v0")
    ctl = controller(bench, make_servo("servo", env))
    try:
        _, info = env.reset(seed=SEED + 1)
        ep = ctl.run_episode(1, info["target_px"])
    finally:
        ctl.close()
    assert ep.reason == "reached"
    after = bench.stats()
    for node in ("robot", "imaging"):
        assert after[node]["malformed"] - before[node]["malformed"] == 4, node
        assert after[node]["unexpected"] - before[node].get("unexpected", 0) == 1, node
        assert after[node].get("malformed_version", 0) >= 1


FAULTS = FaultConfig(loss=0.15, duplicate=0.1, reorder=0.1, corrupt=0.02, jitter_ms=15, seed=5)


def test_under_seeded_faults_the_rules_hold_and_every_episode_ends_with_a_reason() -> None:
    settings = ControllerConfig(measurement_timeout_ms=60, ack_timeout_ms=60, max_iterations=60)
    env = gym.make("CTROCT-Coords-v0")
    t0 = time.monotonic()
    with SimBench(SimBenchConfig(frame_rate_hz=0, seed=SEED, faults=FAULTS)) as b:
        ctl = controller(b, make_servo("servo", env), settings=settings,
                         faults=FAULTS.replace(seed=6))  # fmt: skip
        try:
            episodes = []
            for e in range(2):
                _, info = env.reset(seed=SEED + e)
                episodes.append(ctl.run_episode(e, info["target_px"]))
                b.end_episode((episodes[-1].session, e))
            stats = {**b.stats(), "controller": ctl.stats()}
        finally:
            ctl.close()
    assert time.monotonic() - t0 < 120
    for ep in episodes:
        assert ep.reason in END_REASONS
        frames = [r.frame for r in ep.records]
        assert frames == sorted(set(frames))  # in order, each once
        assert all(r.t_frame_us >= r.t_settled_us for r in ep.records)  # after the move
    assert sum(ep.reason == "reached" for ep in episodes) >= 1
    assert stats["robot"]["outside_limits"] == 0
    total = {k: sum(s[k] for s in stats.values()) for k in (
        "sent", "malformed", "fault_dropped", "fault_duplicated", "fault_reordered",
        "fault_corrupted")}  # fmt: skip
    passed = total["sent"] - total["fault_dropped"]
    copies = passed + total["fault_duplicated"]
    for count, n, rate in ((total["fault_dropped"], total["sent"], FAULTS.loss),
                           (total["fault_duplicated"], passed, FAULTS.duplicate),
                           (total["fault_reordered"], copies, FAULTS.reorder),
                           (total["fault_corrupted"], copies, FAULTS.corrupt)):  # fmt: skip
        assert abs(count - rate * n) <= 4 * np.sqrt(n * rate * (1 - rate)) + 1, (count, n, rate)
    # CRC-32 catches every flipped byte: each corrupted datagram that arrived is counted
    # malformed, and nothing else is (the last ones may still be in flight when counted)
    assert 0 <= total["fault_corrupted"] - total["malformed"] <= 2, total
    kinds = ("tips_duplicate", "tips_reordered")
    assert sum(ep.counts.get(k, 0) for ep in episodes for k in kinds) > 0


def test_25_frames_per_second_with_jitter() -> None:
    faults = FaultConfig(loss=0.05, jitter_ms=40, seed=1)
    env = gym.make("CTROCT-Coords-v0")
    with SimBench(SimBenchConfig(frame_rate_hz=25, seed=SEED, faults=faults)) as b:
        ctl = controller(b, make_servo("servo", env), faults=faults.replace(seed=2))
        try:
            _, info = env.reset(seed=SEED + 3)
            ep = ctl.run_episode(0, info["target_px"])
        finally:
            ctl.close()
        report = b.end_episode((ep.session, 0))
    assert ep.reason == "reached" and ep.counts["tips_stale"] > 0
    frames = report["imaging"]["frames"]
    assert len(ep.records) < frames <= 25 * ep.wall_s + 2  # B-scans between moves, at 25 a s


def test_a_port_in_use_and_a_randomized_config_are_bad_input() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with pytest.raises(ValueError, match=f"cannot bind udp://127.0.0.1:{port}"):
            SimBench(SimBenchConfig(robot_port=port)).start(timeout_s=60)
    with pytest.raises(ValueError, match="randomization"):
        SimBenchConfig(env={"randomization": {"enabled": True}})


def test_the_bridge_imports_no_torch() -> None:
    code = "import sys, ctr_oct_env.bridge\nassert 'torch' not in sys.modules\n"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_a_bench_of_an_unknown_id_is_refused(capsys) -> None:
    with pytest.raises(SystemExit):  # argparse's choices: exit 2 before any process starts
        main(["bridge", "sim", "--env", "nope", "--port", "0"])
    assert "invalid choice: 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--bench", "http://127.0.0.1:5600"], "use udp://HOST:PORT"),
        (["--bench", "udp://127.0.0.1:5600", "--target", "900", "10"], "outside the 500 × 350"),
        (["--policy", "nope"], "unknown policy 'nope'"),
        (["--policy", "servo3d"], "acts in the volume: give X Y Z"),
        (["--policy", "servo", "--target", "10", "10", "5"], "acts in the plane: give X Y"),
        (["--policy", "servo3d", "--target", "10", "10", "5", "--bench-log", "b.csv"],
         "--bench-log: a calibration log holds the plane's task joints"),
    ],
)
def test_bad_bridge_input_is_one_line_and_exit_2(argv: list[str], says: str, capsys) -> None:
    base = {"--policy": "servo", "--bench": "udp://127.0.0.1:5600"}
    args = ["bridge", "run", "--target", "10", "10"]
    for k, v in base.items():
        if k not in argv:
            args += [k, v]
    assert main(args + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ctr-oct bridge: error: ") and says in err[0]


def _lines(proc: subprocess.Popen, n: int, timeout_s: float) -> tuple[list[str], bytes]:
    """The first ``n`` lines of ``proc``'s stdout (read unbuffered) and what came after them,
    or fail after ``timeout_s``."""
    buf, deadline = b"", time.monotonic() + timeout_s
    fd = proc.stdout.fileno()
    while buf.count(b"\n") < n:
        left = deadline - time.monotonic()
        assert left > 0, f"no output from the bench in {timeout_s} s: {buf!r}"
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            chunk = os.read(fd, 4096)
            assert chunk, f"the bench exited: {buf!r}, code {proc.poll()}"
            buf += chunk
    *lines, rest = buf.split(b"\n", n)
    return [line.decode() for line in lines], rest


@pytest.mark.parametrize(("env_id", "policy"), [("CTROCT-Coords-v1", "servo"),
                                               ("CTROCT3D-Coords-v1", "servo3d")])
def test_the_command_line_runs_a_bench_and_a_controller_on_loopback(env_id: str, policy: str,
                                                                    tmp_path: Path) -> None:
    env = gym.make(env_id)
    _, info = env.reset(seed=SEED + 2)
    target = [f"{v:.6f}" for v in info["target_px"]]
    if env_id.startswith("CTROCT3D"):
        target.append(f"{info['target'][2] * 1e6:.6f}")  # µm out of the plane
    cli = [sys.executable, "-m", "ctr_oct_env.cli", "bridge"]
    sim = subprocess.Popen(
        [*cli, "sim", "--port", "0", "--frame-rate", "0", "--seed", str(SEED + 2),
         "--episodes", "1", "--env", env_id], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        (robot_line, imaging_line, _), early = _lines(sim, 3, timeout_s=120)
        robot, imaging = robot_line.split()[-1], imaging_line.split()[-1]
        assert robot.startswith("udp://127.0.0.1:") and imaging.startswith("udp://127.0.0.1:")
        log = tmp_path / "episode.csv"
        run = subprocess.run(
            [*cli, "run", "--policy", policy, "--bench", robot, "--imaging", imaging,
             "--target", *target, "--log", str(log), "--no-progress"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert run.returncode == 0, run.stdout + run.stderr
        assert "ended: reached after" in run.stdout
        rows = list(csv.DictReader(log.open()))
        assert len(rows) > 10 and rows[-1]["reason"] == "reached"
        rest = (early + sim.communicate(timeout=60)[0]).decode()  # --episodes 1: it exits
        assert sim.returncode == 0, rest
        assert "episode 0 ended (stop:reached)" in rest and "0 outside the limits" in rest
    finally:
        if sim.poll() is None:
            sim.kill()  # only the bench this test started, by its pid
            sim.wait(10)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo", "pixel"])
def test_shipped_agents_over_the_bridge_equal_the_env(name: str, bench: SimBench) -> None:
    from ctr_oct_env.bench.bridge import load_policy

    policy, env_id = load_policy(name, EnvConfig())
    episode = 4 + (name == "pixel")  # the bench starts episode e as seed SEED + e
    ref = env_episode(env_id, policy, SEED + episode)
    ctl = controller(bench, policy, env_id, settings=PATIENT)
    try:
        ep = ctl.run_episode(episode, ref["target"])
    finally:
        ctl.close()
    tracked = [np.array([r.tracked_x_px, r.tracked_y_px]) for r in ep.records]
    assert (ep.reason, ep.iterations) == (ref["reason"], ref["steps"])
    assert np.array_equal(np.array(tracked), np.array(ref["tracked"]))


class _ImageProbe:
    """A deterministic policy of the C-scan observation (its channels' mean grey levels): any
    difference between two observations shows in its actions."""

    def __init__(self, k: int) -> None:
        self.k = k

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        means = np.asarray(obs, dtype=np.float64).reshape(obs.shape[0], -1).mean(axis=1)
        return np.tanh((means[: self.k] - means[-self.k :]) / 8.0).astype(np.float32), None


@pytest.mark.parametrize("name", ["probe", pytest.param("pixel3d", marks=pytest.mark.slow)])
def test_a_c_scan_over_the_bridge_is_observed_as_in_the_env(name: str) -> None:
    """A C-scan bench sends each C-scan (SCAN, then its slices' rows): the volume's Image
    observation, the actions and the end over the bridge are the env's, bit for bit."""
    from ctr_oct_env.bench.bridge import load_policy
    from ctr_oct_env.envs.base import versioned

    env_id = "CTROCT3D-Image-v2"  # the version pixel3d observes (its out-of-plane cue)
    config = versioned(EnvConfig.of_family(None, volume=True), 2)
    policy = _ImageProbe(3) if name == "probe" else load_policy(name, config)[0]
    ref = env_episode(env_id, policy, SEED)
    with SimBench(SimBenchConfig(env=config, frame_rate_hz=0, seed=SEED)) as b:
        ctl = Controller(policy, env_id, config, b.robot_address, b.imaging_address,
                         settings=PATIENT)  # fmt: skip
        try:
            ep = ctl.run_episode(0, ref["target"])
        finally:
            ctl.close()
    tracked = [np.array([r.tracked_x_px, r.tracked_y_px, r.tracked_z_m]) for r in ep.records]
    assert (ep.reason, ep.iterations) == (ref["reason"], ref["steps"])
    assert np.array_equal(np.array(tracked), np.array(ref["tracked"]))
    assert np.array_equal(np.array([r.action for r in ep.records[:-1]]), np.array(ref["actions"]))
