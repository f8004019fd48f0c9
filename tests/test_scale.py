"""Ray on loopback, ``ctr-oct sweep`` and ``ctr-oct benchmark`` (local and against a head node).

Ray runs in subprocesses (the CLI), so no Ray state leaks into the test process; every node a
test starts listens on 127.0.0.1 only and is stopped by the process ids it started. Bounded: a
handful of Ray starts, each command with a timeout.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import ctr_oct_env  # noqa: F401
from ctr_oct_env import cli
from ctr_oct_env.agents import across_runs, benchmark
from ctr_oct_env.agents.distributed import LOOPBACK_ENV
from ctr_oct_env.agents.sweep import ITERATION_WEIGHT, objective, score
from ctr_oct_env.baselines.servos import GAIN_VARIANTS, PAPER_GAIN, SERVOS, make_servo
from ctr_oct_env.config import ConfigError

pytest.importorskip("ray")
pytest.importorskip("rliable")
TIMEOUT_S = 240


@pytest.fixture(scope="module")
def ray_env(tmp_path_factory) -> dict[str, str]:
    """The environment of the Ray subprocesses: loopback settings, a token of their own."""
    token = tmp_path_factory.mktemp("ray") / "auth_token"
    token.write_text(secrets.token_hex(32))
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    return {**env, **LOOPBACK_ENV, "RAY_AUTH_TOKEN_PATH": str(token)}


def _ctr_oct(args: list[str], env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ctr_oct_env.cli", *args],
        env=env, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip


def test_tuned_servo_is_a_frozen_preset_with_its_own_gain() -> None:
    import gymnasium as gym

    tuned = SERVOS["servo-tuned"]
    assert "gain" in tuned and tuned["gain"] != PAPER_GAIN
    assert "servo-tuned" not in GAIN_VARIANTS and "servo" in GAIN_VARIANTS
    env = gym.make("CTROCT-Coords-v1")
    assert make_servo("servo-tuned", env).config.gain == tuned["gain"]
    assert make_servo("servo-tuned", env, gain=0.2).config.gain == 0.2
    assert make_servo("servo", env).config.gain == PAPER_GAIN
    xi = env.unwrapped.config.task.tolerance_um
    assert make_servo("servo-tuned", env).config.tolerance_um == xi


def test_a_servo_preset_may_not_fix_the_envs_tolerance(monkeypatch) -> None:
    from ctr_oct_env.baselines import servos

    monkeypatch.setattr(servos, "preset_text", lambda _: "gain: 0.5\ntolerance_um: 10\n")
    with pytest.raises(ConfigError, match="come from the env"):
        servos.servo_preset("x.yaml")
    monkeypatch.setattr(servos, "preset_text", lambda _: "gain: 5\n")
    with pytest.raises(ConfigError, match="gain"):
        servos.servo_preset("x.yaml")


def test_objective_puts_success_first() -> None:
    assert objective(1.0, 36) > objective(0.97, 12)  # 3 points of success beat 24 iterations
    assert objective(1.0, 13) > objective(1.0, 36)
    assert objective(0.5, 10) == pytest.approx(0.5 - ITERATION_WEIGHT * 10)
    assert score([], 100)["iterations_mean"] == 100  # nothing succeeded: the episode limit


_LISTENERS = """
import json, os, subprocess
from ctr_oct_env.agents.distributed import start_ray
ray, started = start_ray(num_cpus=1)
ray.get(ray.remote(lambda: 1).remote())
def children(pid):
    out = set()
    for p in os.listdir('/proc'):
        try:
            ppid = int(open(f'/proc/{p}/stat').read().rsplit(')', 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid:
            out |= {int(p)} | children(int(p))
    return out
mine = {os.getpid()} | children(os.getpid())
lines = subprocess.run(['ss', '-ltnpH'], capture_output=True, text=True).stdout.splitlines()
print(json.dumps([l.split()[3] for l in lines if any(f'pid={p},' in l for p in mine)]))
ray.shutdown()
"""


def test_a_local_ray_listens_on_loopback_only(ray_env, tmp_path) -> None:
    if subprocess.run(["ss", "-V"], capture_output=True).returncode != 0:
        pytest.skip("ss (iproute2) is not installed")
    out = subprocess.run(
        [sys.executable, "-c", _LISTENERS], env=ray_env, cwd=tmp_path,
        capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    addresses = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(addresses) >= 3, addresses  # GCS, raylet, workers: something was checked
    hosts = [a.rsplit(":", 1)[0] for a in addresses]
    assert all(h in ("127.0.0.1", "[::ffff:127.0.0.1]", "[::1]") for h in hosts), addresses


@pytest.mark.slow
def test_sweep_of_the_servo_writes_a_preset_the_registry_reads(ray_env, tmp_path) -> None:
    out = tmp_path / "sweep"
    args = ["sweep", "servo", "--trials", "3", "--episodes", "4", "--rungs", "2", "--cpus", "1"]
    done = _ctr_oct([*args, "--out", str(out)], ray_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "best of 3 trials" in done.stdout
    best = yaml.safe_load((out / "best.yaml").read_text())
    from ctr_oct_env.baselines.visual_servo import ServoConfig

    ServoConfig(**best)  # the format of configs/servo_tuned.yaml
    info = json.loads((out / "sweep.json").read_text())
    assert info["tuning_seeds"] == "500000-500003" and len(info["trials"]) == 3
    assert all(t["episodes"] in (2, 4) for t in info["trials"])  # ASHA rungs of 2 episodes


@pytest.mark.slow
def test_sweep_of_the_3d_servo_writes_a_preset_the_3d_registry_reads(ray_env, tmp_path) -> None:
    out = tmp_path / "sweep3d"
    args = ["sweep", "servo3d", "--trials", "2", "--episodes", "2", "--rungs", "1", "--cpus", "1"]
    done = _ctr_oct([*args, "--out", str(out)], ray_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "best of 2 trials" in done.stdout
    text = (out / "best.yaml").read_text()
    assert "`ctr-oct sweep servo3d --trials 2 --episodes 2 --rungs 1 --seed 0 --cpus 1`" in text
    from ctr_oct_env.baselines.servo3d import Servo3DConfig

    Servo3DConfig(**yaml.safe_load(text))  # the format of configs/servo3d_tuned.yaml
    info = json.loads((out / "sweep.json").read_text())
    assert info["tuning_seeds"] == "500000-500001" and info["context"]["env_id"] == (
        "CTROCT3D-Coords-v1"
    )


def _spec(tmp_path: Path, agents: list[dict], seeds: list[int]) -> Path:
    spec = {
        "name": "micro", "agents": agents, "seeds": seeds, "tasks": ["xy"], "episodes": 2,
        "conditions": ["nominal"], "servos": ["servo"],
    }  # fmt: skip
    file = tmp_path / "micro.yaml"
    file.write_text(yaml.safe_dump(spec))
    return file


def _tiny_sac(tmp_path: Path) -> Path:
    from ctr_oct_env.agents.config import load_config

    cfg = load_config("sac", "CTROCT-Coords-v1", n_timesteps=128)
    cfg.vec_env, cfg.n_envs, cfg.eval_freq, cfg.eval_episodes = "dummy", 1, 128, 1
    cfg.hyperparameters["learning_starts"] = 64
    file = tmp_path / "sac_tiny.yaml"
    file.write_text(cfg.to_zoo_yaml())
    return file


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _processes_of(marker: str) -> set[int]:
    """Processes whose command line names ``marker`` (the head's temp dir) and their children."""
    parents: dict[int, int] = {}
    found = set()
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            parents[int(p)] = int(Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if marker in cmd:
            found.add(int(p))
    grown = True
    while grown:
        more = {p for p, pp in parents.items() if pp in found} - found
        found |= more
        grown = bool(more)
    return found


def _stop(pids: set[int]) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p) for p in pids):
            time.sleep(0.2)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


@pytest.mark.slow
def test_micro_benchmark_through_a_started_head_node_is_resumable(ray_env, tmp_path) -> None:
    temp = Path("/tmp") / f"ctr_oct_ray_{secrets.token_hex(4)}"  # short: Ray's socket paths
    port = _free_port()
    head = subprocess.run(
        [str(Path(sys.executable).parent / "ray"), "start", "--head",
         "--node-ip-address", "127.0.0.1", "--port", str(port),
         "--num-cpus", "2", "--include-dashboard=false", "--disable-usage-stats",
         "--temp-dir", str(temp)],
        env=ray_env, capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip
    started = _processes_of(str(temp))
    try:
        assert head.returncode == 0, head.stderr[-2000:]
        assert started, "ray start left no process behind"
        spec = _spec(tmp_path, [{"name": "sac", "algo": "sac", "config": str(_tiny_sac(tmp_path))}],
                     [0, 1])  # fmt: skip
        out = tmp_path / "bench"
        args = ["benchmark", "--spec", str(spec), "--out", str(out), "--cpus-per-run", "1",
                "--address", f"127.0.0.1:{port}"]  # fmt: skip
        first = _ctr_oct(args, ray_env, tmp_path)
        assert first.returncode == 0, first.stderr[-3000:]
        for run in ("sac_coords_xy_s0", "sac_coords_xy_s1"):
            record = json.loads((out / "runs" / run / "run.json").read_text())
            assert record["status"] == "done" and len(record["episodes"]["nominal"]) == 2
        report = (out / "report.md").read_text()
        assert "## Across runs, nominal" in report and "| sac | 2 |" in report
        assert "sac vs servo" in report and (out / "performance_profile.png").is_file()
        again = _ctr_oct(args, ray_env, tmp_path)  # resumable: nothing left to run
        assert again.returncode == 0, again.stderr[-3000:]
        info = json.loads((out / "benchmark.json").read_text())
        assert sorted(info["skipped"]) == ["sac_coords_xy_s0", "sac_coords_xy_s1", "servo_xy"]
    finally:
        _stop(started | _processes_of(str(temp)))
    assert not any(_alive(p) for p in started)


@pytest.mark.slow
def test_a_failing_run_is_retried_once_then_reported(ray_env, tmp_path) -> None:
    broken = tmp_path / "broken.yaml"
    text = _tiny_sac(tmp_path).read_text().replace("learning_rate: 0.001", "learning_rate: lin_x")
    assert "lin_x" in text
    broken.write_text(text)  # the worker raises reading the schedule, on every attempt
    spec = _spec(tmp_path, [{"name": "bad", "algo": "sac", "config": str(broken)}], [0])
    out = tmp_path / "bench"
    args = ["benchmark", "--spec", str(spec), "--out", str(out), "--cpus", "1"]
    done = _ctr_oct(args, ray_env, tmp_path)
    assert done.returncode == 1, done.stderr[-3000:]
    assert "failed twice: bad_coords_xy_s0" in done.stderr
    assert "bad_coords_xy_s0 failed, retrying" in done.stdout
    record = json.loads((out / "runs" / "bad_coords_xy_s0" / "run.json").read_text())
    assert record["status"] == "failed" and record["attempts"] == 2
    assert "## Failed runs" in (out / "report.md").read_text()


def test_spec_errors_name_the_bad_value(tmp_path) -> None:
    assert benchmark.shipped_specs() == ["default", "pixels", "precision", "precision_5um",
                                         "transfer"]
    spec = benchmark.load_spec("default")
    assert [a.name for a in spec.agents] == ["ppo", "sac"] and spec.seeds == [0, 1, 2, 3, 4]
    assert spec.servos == ["servo", "servo-tuned"] and spec.tasks == ["xy"]
    pixels = benchmark.load_spec("pixels")
    assert [(a.name, a.algo) for a in pixels.agents] == [("pixel", "sac")]
    assert pixels.tolerance_um == 10
    assert len(benchmark.runs(spec)) == 10
    for bad, message in [
        ({"agents": [{"algo": "a2c"}]}, "unknown algo 'a2c'"),
        ({"agents": [{"algo": "ppo"}], "servos": ["servo-x"]}, "unknown servo(s) ['servo-x']"),
        ({"agents": [{"algo": "ppo"}], "seeds": [1, 1]}, "seeds must be distinct"),
        ({"agents": [{"algo": "ppo"}], "colour": 1}, "unknown keys ['colour']"),
        ({"agents": []}, "no agents"),
        ({"agents": [{"algo": "ppo"}], "tolerance_um": -5}, "tolerance_um must be a positive"),
        ({"agents": [{"algo": "ppo"}], "eval_config": "calibration:lab"},
         "the calibration scenarios are ['calibration:bench', 'calibration:calibrated']"),
        ({"agents": [{"algo": "ppo", "env_config": "nowhere"}]}, "unknown preset 'nowhere'"),
    ]:
        file = tmp_path / "bad.yaml"
        file.write_text(yaml.safe_dump(bad))
        with pytest.raises(ValueError, match=re.escape(message)):
            benchmark.load_spec(str(file))
    argv = ["benchmark", "--spec", "nope"]
    assert cli.main(argv) == 2
    assert cli.main(["benchmark", "--seeds", "0", "--publish", str(tmp_path)]) == 2


def test_the_precision_spec_trains_and_evaluates_everyone_at_its_tolerance(tmp_path) -> None:
    spec = benchmark.load_spec("precision")
    agents = [a.name for a in spec.agents]
    assert spec.tolerance_um == 10 and agents == ["ppo", "residual", "tolerance", "finish"]
    runs = benchmark.runs(spec)
    assert len(runs) == 20 and {r.tolerance_um for r in runs} == {10}
    for r in runs:  # every agent trains at the spec's ξ, the residual on the tuned servo
        task = r.config["env_kwargs"]["config"]["task"]
        assert task["tolerance_um"] == 10
        assert (r.config["residual"] is not None) == (r.agent == "residual")
        # the tolerance-conditioned agent draws ξ per episode and is told it
        assert (task.get("tolerance_range_um") == [5, 60]) == (r.agent == "tolerance")
        assert task.get("observe_tolerance", False) == (r.agent == "tolerance")
        # the finisher's runs train as ppo's (the same config but for the finish block)
        assert (r.config["finish"] is not None) == (r.agent == "finish")
    ppo, finish = ([r for r in runs if r.agent == a] for a in ("ppo", "finish"))
    for a, b in zip(ppo, finish, strict=True):
        assert {**a.config, "finish": None} == {**b.config, "finish": None}
    # a run of a spec without tolerance_um keeps the fingerprint it had before the field existed
    plain = benchmark.runs(benchmark.load_spec("default"))[0]
    assert plain.tolerance_um is None and "residual" in plain.config
    tighter = benchmark.Run(**{**plain.__dict__, "tolerance_um": 10})
    assert plain.fingerprint() != tighter.fingerprint()
    finer = benchmark.runs(benchmark.load_spec("precision_5um"))  # its ξ replaces the configs'
    assert {r.config["env_kwargs"]["config"]["task"]["tolerance_um"] for r in finer} == {5}
    assert {r.tolerance_um for r in finer} == {5}
    # an agent may train at another ξ than the spec evaluates at (one that aims inside it)
    file = tmp_path / "margin.yaml"
    file.write_text(yaml.safe_dump({"agents": [{"algo": "ppo", "train_tolerance_um": 5}],
                                    "tolerance_um": 10, "seeds": [0]}))  # fmt: skip
    (margin,) = benchmark.runs(benchmark.load_spec(str(file)))
    assert margin.config["env_kwargs"]["config"]["task"]["tolerance_um"] == 5
    assert margin.tolerance_um == 10
    file.write_text(yaml.safe_dump({"agents": [{"algo": "ppo", "train_tolerance_um": 0}]}))
    with pytest.raises(ValueError, match="agent 'ppo': train_tolerance_um must be a positive"):
        benchmark.load_spec(str(file))


def test_the_transfer_spec_trains_on_the_calibrated_simulator_and_evaluates_on_the_bench() -> None:
    from ctr_oct_env.calibration.transfer import resolve
    from ctr_oct_env.envs import EnvConfig

    spec = benchmark.load_spec("transfer")
    assert spec.eval_config == "calibration:bench" and spec.conditions == ["nominal"]
    runs = benchmark.runs(spec)
    assert len(runs) == 30 and {r.eval_config for r in runs} == {"calibration:bench"}
    bench, calibrated = resolve("calibration:bench"), resolve("calibration:calibrated")
    trained_on = {r.agent: r.config["env_kwargs"].get("config") for r in runs}
    assert trained_on == {f"{algo}-{on}": config for algo in ("ppo", "sac")
                          for on, config in (("nominal", None), ("calibrated", calibrated),
                                             ("bench", bench))}  # fmt: skip
    nominal = EnvConfig()
    for config in (bench, calibrated):  # another robot and probe than the nominal, same task
        loaded = EnvConfig.from_any(config)
        assert loaded.task == nominal.task and loaded.sim.robot != nominal.sim.robot
        assert loaded.sim.probe is not None
    plain = benchmark.runs(benchmark.load_spec("default"))[0]  # unchanged without eval_config
    on_bench = benchmark.Run(**{**plain.__dict__, "eval_config": "calibration:bench"})
    assert plain.fingerprint() != on_bench.fingerprint()


def test_a_finished_run_folder_with_another_config_is_refused(tmp_path) -> None:
    record = {"status": "done", "fingerprint": "a", "id": "r"}
    (tmp_path / "run.json").write_text(json.dumps(record))
    assert benchmark._finished(tmp_path, "a")["id"] == "r"
    with pytest.raises(ValueError, match="another config"):
        benchmark._finished(tmp_path, "b")


def _record(agent: str, seed: int, success: float, error: float, steps: float) -> dict:
    eps = [{"final_error_um": error + i, "failure": False, "success": True,
            "bench_s": 0.1 * steps + 0.01 * i} for i in range(4)]  # fmt: skip
    res = {"success_rate": success, "final_error_median_um": error,
           "iterations_to_success_median": steps}  # fmt: skip
    return {"agent": agent, "task": "xy", "seed": seed, "results": {"nominal": res},
            "episodes": {"nominal": eps}, "id": f"{agent}_{seed}", "timesteps": 10,
            "train_s": 1.0, "eval_s": 1.0}  # fmt: skip


@pytest.mark.slow
def test_rliable_aggregates_over_runs(tmp_path) -> None:
    spec = benchmark.Spec("t", [benchmark.AgentEntry("ppo", "ppo", "CTROCT-Coords-v1")],
                          [0, 1, 2, 3], conditions=["nominal"], servos=["servo"])  # fmt: skip
    records = [_record("ppo", s, 1.0, e, 10) for s, e in enumerate([10, 12, 14, 100])]
    servos = [_record("servo", 0, 0.98, 24, 36)]
    agg = across_runs.aggregate(records, servos, spec)
    c = agg["conditions"]["nominal"]
    iqm, median = c["points"]["final_error_median_um"]["ppo"]
    assert iqm == pytest.approx(13.0) and median == pytest.approx(13.0)  # 100 is trimmed
    lo, hi = c["intervals"]["final_error_median_um"]["ppo"][:, 0]
    assert lo <= iqm <= hi and hi > lo
    assert c["runs"] == {"ppo": 4, "servo": 1}
    p_error = c["improvement"]["final_error_median_um"]["point"]["ppo,servo"]
    assert p_error == pytest.approx(0.75)  # 3 of 4 runs have a lower error than the servo
    # bench time to success from the episode rows: a run's median, IQM over runs
    assert c["points"]["bench_s_to_success_median"]["ppo"][0] == pytest.approx(1.015)
    assert c["improvement"]["bench_s_to_success_median"]["point"]["ppo,servo"] == 1.0
    profile = c["profile"]["ppo"]
    assert profile[0] == 0.0 and profile[-1] == 0.75 and all(profile[:-1] <= profile[1:])
    text = across_runs.table(agg, "nominal") + across_runs.improvement_table(agg)
    assert "| ppo | 4 |" in text and "ppo vs servo" in text
    assert across_runs.plots(agg, tmp_path) == ["interval_estimates.png", "performance_profile.png"]
    # the same records aggregate to the same intervals on every call (rliable's resamples come
    # from NumPy's global generator, which the aggregate seeds and gives back)
    varied = [_record("ppo", s, 0.5 + 0.04 * s, 5.0 + s**1.5, 9 + s) for s in range(12)]
    first = across_runs.aggregate(varied, servos, spec)["conditions"]["nominal"]
    np.random.seed(123)  # noqa: NPY002 (another global state than the first call's)
    state = np.random.get_state()  # noqa: NPY002
    again = across_runs.aggregate(varied, servos, spec)["conditions"]["nominal"]
    for key, interval in first["intervals"].items():
        np.testing.assert_array_equal(again["intervals"][key]["ppo"], interval["ppo"])
    np.testing.assert_array_equal(np.random.get_state()[1], state[1])  # noqa: NPY002


def test_bench_time_is_scored_only_where_every_run_recorded_it() -> None:
    timed = [_record("ppo", 0, 1.0, 10.0, 10.0)]
    untimed = [{**timed[0], "episodes": {"nominal": [
        {k: v for k, v in e.items() if k != "bench_s"} for e in timed[0]["episodes"]["nominal"]
    ]}}]  # fmt: skip
    keys = [[k for k, *_ in across_runs.scores_of(r)] for r in (timed, untimed)]
    assert across_runs.BENCH_KEY in keys[0] and across_runs.BENCH_KEY not in keys[1]
    assert "bench s" in across_runs.runs_table(timed)
    assert "bench s" not in across_runs.runs_table(untimed)
    assert across_runs.bench_to_success_s(timed[0]["episodes"]["nominal"]) == pytest.approx(1.015)


def test_a_run_made_before_bench_time_is_retimed_only_if_its_episodes_repeat(tmp_path) -> None:
    old = {"id": "r", "episodes": {"nominal": [
        {"seed": 1, "success": True, "steps": 9, "reason": "reached", "final_error_um": 4.5,
         "error": None}]}}  # fmt: skip
    assert benchmark._untimed(old)
    again = {"nominal": [{**old["episodes"]["nominal"][0], "bench_s": 1.25}]}
    record = benchmark.retimed(old, again, tmp_path)
    assert not benchmark._untimed(record)
    assert json.loads((tmp_path / "run.json").read_text())["episodes"] == again
    moved = {"nominal": [{**again["nominal"][0], "final_error_um": 4.6}]}
    with pytest.raises(ValueError, match="gave other nominal episodes"):
        benchmark.retimed(old, moved, tmp_path)


def test_a_run_of_an_older_finisher_is_evaluated_again_not_trained_again(tmp_path, monkeypatch):
    from ctr_oct_env.agents.finish import VERSION

    runs = {r.agent: r for r in benchmark.runs(benchmark.load_spec("precision"))}
    old = {"id": "finish_coords_xy_s0", "model": "best_model.zip", "results": {}, "episodes": {}}
    assert benchmark._stale_finisher(runs["finish"], old)  # recorded before versions: 1
    assert not benchmark._stale_finisher(runs["finish"], {**old, "finisher": VERSION})
    assert not benchmark._stale_finisher(runs["ppo"], old)  # no finisher, nothing to redo
    calls = []
    rows = {"nominal": [{"seed": 1, "success": True}]}
    monkeypatch.setattr(benchmark, "_evaluate_model",
                        lambda run, model: calls.append(model) or ({"nominal": {}}, rows))
    record = benchmark.reevaluated(runs["finish"], old, tmp_path)
    assert calls == [tmp_path / "best_model.zip"] and record["finisher"] == VERSION
    assert json.loads((tmp_path / "run.json").read_text())["episodes"] == rows
