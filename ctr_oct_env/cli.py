"""The ``ctr-oct`` command line. Heavy modules (torch, SB3) are imported inside subcommands only."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ctr_oct_env.seeds import HELD_OUT_SEED  # a module of constants: no heavy import

Handler = Callable[[argparse.Namespace], int]


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's default after its help (not for flags, options left unset, or a help that
    names its default in words); descriptions wrapped paragraph by paragraph, and a paragraph
    that starts indented (a list) kept line for line."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or action.default is False or "default" in text:
            return text
        return super()._get_help_string(action)

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        fill = argparse.HelpFormatter._fill_text
        return "\n\n".join(
            "\n".join(self._item(line, width, indent) for line in par.splitlines())
            if par.startswith(" ")
            else fill(self, par, width, indent)
            for par in text.split("\n\n")
        )

    @staticmethod
    def _item(line: str, width: int, indent: str) -> str:
        """A list line ``  name  what it is``, wrapped under its text."""
        import re
        import textwrap

        head = re.match(r"\s*\S+\s+", line)
        hang = " " * (head.end() if head else 0)
        return textwrap.fill(line, width, initial_indent=indent, subsequent_indent=indent + hang,
                             drop_whitespace=True, replace_whitespace=False)  # fmt: skip


class Parser(argparse.ArgumentParser):
    """An ArgumentParser with :class:`HelpFormatter` (its subcommands' parsers are Parsers)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def _takes(what: str, duration: str) -> str:
    """A command's description: what it does, then roughly how long it takes."""
    return f"{what}\n\nTakes {duration}."


def _bench(args: argparse.Namespace) -> int:
    from ctr_oct_env import bench

    print(bench.run(args.name, as_json=args.json, quick=args.quick, publish=args.publish,
                    split=args.split, version=args.env_version))
    return 0


def _bench_phrase(name: str) -> str:
    """The first sentence of bench module ``name``'s docstring, after its ``ctr-oct bench NAME``
    label (read from the source: importing every bench would slow every command down)."""
    import ast
    import importlib.util

    origin = importlib.util.find_spec(f"ctr_oct_env.bench.{name}").origin
    doc = ast.get_docstring(ast.parse(Path(origin).read_text(encoding="utf-8"))) or ""
    first = " ".join(doc.split("\n\n")[0].split())
    first = first.split(": ", 1)[1] if first.startswith("``") and ": " in first else first
    return first.split(". ")[0].removesuffix(".")


def _add_bench(sub: argparse._SubParsersAction) -> None:
    from ctr_oct_env.bench import BENCHES

    width = max(map(len, BENCHES))
    names = "\n".join(f"  {n:<{width}}  {_bench_phrase(n)}" for n in BENCHES)
    p = sub.add_parser(
        "bench",
        help="measurements on this machine: simulator speed, evaluations and studies",
        description=_takes(
            "Measurements on this machine: the simulator's speed, evaluations and studies of its "
            f"parts. Each prints a table (--json: the figures). NAME, one of:\n\n{names}",
            "from seconds to tens of minutes, depending on NAME (--quick: a smoke run)",
        ),
    )
    p.add_argument("name", choices=BENCHES, metavar="NAME", help="the measurement (see above)")
    p.add_argument("--json", action="store_true", help="print one JSON object of the figures")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    p.add_argument("--split", choices=("test", "validation", "tuning"), default=None,
                   help="lost: the rates' seed range (default test, the published; validation "
                   "confirms a threshold decision; its sweep always runs on tuning seeds)")
    p.add_argument("--env-version", type=int, choices=(0, 1), default=None,
                   help="lost: the env version of its episodes (default 1, the latest)")
    _add_publish(p)
    p.set_defaults(handler=_bench)


def _render(args: argparse.Namespace) -> int:
    from ctr_oct_env.baselines.showcase import servo_frames, with_legend
    from ctr_oct_env.oct.render import write_gif, write_png

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.volume:
        from ctr_oct_env.baselines.showcase import write_volume_figure

        png = write_volume_figure(Path(args.publish or out) / "volume3d.png")
        print(f"wrote {png} (the 3-D task: C-scan slices and the servo's tip path)")
        return 0
    bscan, frames = servo_frames(seed=args.seed, steps=args.steps)
    write_png(out / "bscan.png", bscan)
    write_png(out / "episode_end.png", with_legend(frames[-1]))  # the marks' legend under it
    write_gif(out / "tip.gif", frames, fps=args.fps)
    # the same start under the imager before issue 11 (configs/imaging_legacy.yaml), left of it
    import numpy as np

    from ctr_oct_env.oct import ImagingConfig

    legacy = {"sim": {"imaging": ImagingConfig.from_any("legacy").model_dump()}}
    old, _ = servo_frames(seed=args.seed, steps=1, config=legacy)
    gap = np.full((bscan.shape[0], 8), 255, dtype=np.uint8)
    write_png(out / "bscan_compare.png", np.concatenate([old, gap, bscan], axis=1))
    print(f"wrote {out}/bscan.png, bscan_compare.png (legacy | now), episode_end.png and tip.gif "
          f"({len(frames)} frames)")
    if args.publish:
        import shutil

        folder = Path(args.publish)
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(out / "bscan.png", folder / "bscan_default.png")
        shutil.copy(out / "episode_end.png", folder / "servo_episode.png")
        shutil.copy(out / "bscan_compare.png", folder / "bscan_compare.png")
        print(f"published bscan_default.png, bscan_compare.png and servo_episode.png to "
              f"{folder}/")
    return 0


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="write a B-scan PNG and a GIF of the servo moving the tip (tracked, drawn)",
        description=_takes(
            "A B-scan PNG, the same start under the legacy imager beside it, and a GIF of the "
            "servo moving the tip (the tracked position drawn).",
            "seconds (--volume: about a minute)",
        ),
    )
    p.add_argument("--out", default="render", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="episode seed: the start and the target")
    p.add_argument("--steps", type=int, default=60, help="GIF frames (control iterations)")
    p.add_argument("--fps", type=float, default=8.0, help="GIF frames per second")
    p.add_argument("--volume", action="store_true",
                   help="the 3-D task instead: C-scan slices and the 3-D servo's tip path")
    _add_publish(p)
    p.set_defaults(handler=_render)


def _servo(args: argparse.Namespace) -> int:
    if not args.table2:
        raise ValueError("nothing to do: pass --table2 (the paper's Table II protocol)")
    from ctr_oct_env.baselines.table2 import headline, is_volume, run_table2

    if is_volume(args.env) and args.publish:
        raise ValueError(f"--publish: the volume's rows ({args.env}) are published by "
                         "ctr-oct bench servo3d --publish")  # fmt: skip
    table, result = run_table2(
        args.out, episodes=args.episodes, seed=args.seed, servos=args.servos or None,
        config=args.config, say=lambda line: print(line, file=sys.stderr, flush=True),
        env_id=args.env,
    )  # fmt: skip
    print(table)
    print(headline(result["results"]))
    print(f"report written to {args.out}/")
    if args.publish:
        _publish_table2(args, result)
    return 0


def _publish_table2(args: argparse.Namespace, result: dict) -> None:
    import shutil

    from ctr_oct_env import publish
    from ctr_oct_env.baselines.table2 import PAPER_SERVO, headline, markdown

    folder = Path(args.publish)
    seed = f" --seed {args.seed}" if args.seed != HELD_OUT_SEED else ""
    command = f"ctr-oct servo --table2 --episodes {args.episodes}{seed} --publish"
    paper = [r for r in result["results"] if r[1] == PAPER_SERVO]
    body = markdown(paper) + "\n" + headline(result["results"]) + "\n"
    publish.write_result("table2_paper", body, command, folder)
    publish.write_result("table2_servos", markdown(result["results"]), command, folder)
    for fig in result["figures"]:
        shutil.copy(Path(args.out) / fig, folder / fig)
    print(f"published table2_paper, table2_servos and figures to {folder}/")


def _add_servo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "servo",
        help="the paper's visual servo: Table II in simulation (needs --table2)",
        description=_takes(
            "The paper's Table II protocol in simulation (X, Y and 2-D rows at the paper's λ and "
            "ξ) for the servo and its variants: a table, CSVs and figures in the paper's style. "
            "It does nothing without --table2 (the only protocol so far).",
            "a few minutes with the defaults on a 2-core machine",
        ),
    )
    p.add_argument("--table2", action="store_true", help="run the paper's Table II protocol "
                   "(required: without it the command stops with an error)")  # fmt: skip
    p.add_argument("--episodes", type=int, default=30, help="seeded episodes per row")
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED,
                   help="first episode seed (default: the test split's, ctr_oct_env.seeds)")
    p.add_argument(
        "--servos",
        nargs="*",
        help="servo, servo-broyden, servo-adaptive, servo-broyden-adaptive (default: all four; "
        "a volume id: servo3d)",
    )
    p.add_argument("--env", default="CTROCT-Coords-v1",
                   help="a Coords id: the plane's (the paper's rows) or CTROCT3D-Coords-v1 (the "
                   "volume's rows, servo3d at each row's λ)")  # fmt: skip
    p.add_argument("--config", default=None, help="env preset or YAML (default: the built-in)")
    p.add_argument("--out", default="reports/table2", help="report folder")
    _add_publish(p)
    p.set_defaults(handler=_servo)


def _add_publish(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--publish",
        nargs="?",
        const="docs/results",
        default=None,
        help="also write the result fragments the docs show (default folder: docs/results)",
    )


def _train(args: argparse.Namespace) -> int:
    if args.timesteps is not None and args.timesteps < 1:
        raise ValueError(f"--timesteps must be a positive number of steps, got {args.timesteps}")
    from ctr_oct_env.agents.config import load_config, short_name
    from ctr_oct_env.agents.train import train

    cfg = load_config(
        args.algo,
        args.env,
        args.config,
        seed=args.seed,
        n_timesteps=args.timesteps,
        n_envs=args.n_envs,
        vec_env=args.vec_env,
    )
    out = args.out or f"runs/{args.algo}_{short_name(args.env)}_s{cfg.seed}"
    folder = train(cfg, out, resume=args.resume, progress_bar=not args.no_progress)
    print(f"model, statistics, config and learning curve written to {folder}/")
    return 0


def _add_train(sub: argparse._SubParsersAction) -> None:
    from ctr_oct_env.agents.config import ALGOS, VEC_ENVS
    from ctr_oct_env.registration import PLANE_IDS, VOLUME_IDS

    p = sub.add_parser(
        "train",
        help="train an SB3 agent (PPO, SAC, TD3, SAC+HER)",
        description=_takes(
            "Train a stable-baselines3 agent on an env id with the config of "
            "configs/agents/ALGO_ENV.yaml (rl-zoo3 format): the model, its best model, "
            "VecNormalize statistics, meta.json and a learning curve go to the run folder, which "
            "`ctr-oct evaluate --policies RUN` evaluates.",
            "minutes to tens of minutes with the shipped configs on a 2-core machine "
            "(--timesteps: less)",
        ),
    )
    p.add_argument("--algo", required=True, choices=ALGOS, help="the algorithm (required)")
    p.add_argument("--env", default="CTROCT-Coords-v1", choices=PLANE_IDS + VOLUME_IDS,
                   metavar="ENV", help=f"env id: {', '.join(PLANE_IDS + VOLUME_IDS)}")  # fmt: skip
    p.add_argument("--config", default=None, help="YAML (default: configs/agents/ALGO_ENV.yaml)")
    p.add_argument("--seed", type=int, default=None, help="overrides the config's seed")
    p.add_argument("--timesteps", type=int, default=None, help="overrides n_timesteps")
    p.add_argument("--n-envs", type=int, default=None, help="overrides n_envs (parallel envs)")
    p.add_argument(
        "--vec-env",
        default=None,
        choices=VEC_ENVS,
        help="native: the batched vector env (default); subproc: one process per env; dummy",
    )
    p.add_argument("--resume", default=None, help="checkpoint zip to continue from")
    p.add_argument("--out", default=None, help="run folder (default: runs/ALGO_ENV_sSEED)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_train)


def _evaluate(args: argparse.Namespace) -> int:
    from ctr_oct_env.agents.evaluate import (
        evaluate,
        legend,
        publish_results,
        publish_samples,
        publish_tolerance,
        sample_conditions,
    )
    from ctr_oct_env.registration import VOLUME_IDS

    if args.split != "test" and (args.seeds or args.publish):
        raise ValueError(f"--split {args.split} takes neither --seeds nor --publish (published "
                         "figures are measured on the test split)")  # fmt: skip
    custom = args.env or args.seeds or args.task or args.config
    if args.publish and (custom or (args.policies and not args.per_sample)
                         or (args.nominal_only and args.tolerance_um is None)):  # fmt: skip
        raise ValueError("--publish takes the default protocol only (no --policies, --env, ...; "
                         "the volume's tables: `ctr-oct bench eval3d --publish`)")  # fmt: skip
    conditions = ("nominal",) if args.nominal_only else ("nominal", "randomized")
    if args.per_sample:
        if args.nominal_only or args.tolerance_um is not None:
            raise ValueError("--per-sample takes neither --nominal-only nor --tolerance-um")
        conditions = ("nominal", *sample_conditions(args.config, args.env in VOLUME_IDS))
    md, result = evaluate(
        policies=args.policies,
        env_id=args.env,
        episodes=args.episodes,
        seeds=args.seeds,
        out=args.out,
        config=args.config,
        task=args.task,
        conditions=conditions,
        progress=not args.no_progress,
        tolerance_um=args.tolerance_um,
        say=lambda line: print(line, file=sys.stderr, flush=True),
        split=args.split,
    )
    seeds = result["meta"]["seeds"]
    task = args.task or "from the config"
    print(f"{args.split if not args.seeds else 'given'} seeds {seeds[0]}-{seeds[-1]}, "
          f"{len(seeds)} episodes per policy and condition, task {task}")  # fmt: skip
    print(md)
    print(legend(result["meta"]))
    print(f"report written to {args.out}/report.md")
    command = f"ctr-oct evaluate --episodes {args.episodes}"
    if args.publish and args.tolerance_um is not None:
        command += f" --tolerance-um {args.tolerance_um:g}"
        command += " --nominal-only --publish" if args.nominal_only else " --publish"
        name = publish_tolerance(result, command, Path(args.publish))
        print(f"published {name} to {args.publish}/")
    elif args.publish and args.per_sample:
        command += " --per-sample"
        if args.policies:
            command += " --policies " + " ".join(args.policies)
        publish_samples(result, command + " --publish", Path(args.publish))
        print(f"published eval_samples to {args.publish}/")
    elif args.publish:
        publish_results(result, Path(args.out), command + " --publish", Path(args.publish))
        print(f"published the evaluation fragments to {args.publish}/")
    return 0


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    from ctr_oct_env.agents.loading import DEFAULT_POLICIES

    p = sub.add_parser(
        "evaluate",
        help="servo vs trained agents on held-out seeded episodes",
        description=_takes(
            "Compare policies on the same held-out starts and targets, nominal and "
            "domain-randomized; prints a table per condition with its legend and writes the "
            "report folder. Loading a model file unpickles it (runs code): trusted files only.",
            "a few minutes with the defaults on a 2-core machine, and a minute or a few more on "
            "the first run (the kernels compile)",
        ),
    )
    p.add_argument(
        "--env",
        default=None,
        help="the id to run on, any plane or volume id: on a Coords id each policy runs on the "
        "id it observes at that version (pixel agents on the Image id), on another id only the "
        "policies that observe it (default: each policy's own, latest version); "
        "CTROCT3D-Coords-v1 runs the volume's task (default policies servo3d, servo3d-fast, "
        "servo3d-tuned and the shipped volume models)",
    )
    p.add_argument(
        "--policies",
        nargs="+",
        default=None,
        metavar="POLICY",
        help="servo, servo-broyden, servo-adaptive, servo-broyden-adaptive, servo-tuned, "
        "ppo, sac, pixel, tolerance; servo3d, servo3d-fast, servo3d-tuned, sac3d, ppo3d, pixel3d "
        "(shipped) or model folders / zips (a run folder: its final model.zip); "
        "a Coords agent + '+finish' (ppo+finish) runs with the Jacobian finisher "
        f"(default: {' '.join(DEFAULT_POLICIES)}; on a volume id its servos and shipped models)",
    )
    p.add_argument("--episodes", type=int, default=100, help="held-out episodes per policy")
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        help="explicit episode seeds (default: the --split's; test: 1000000, 1000001, ...)",
    )
    p.add_argument(
        "--split",
        choices=("test", "validation", "tuning"),
        default="test",
        help="the episodes' seed range (ctr_oct_env.seeds): decide on validation, publish test",
    )
    p.add_argument("--task", default=None, choices=("x", "y", "xy", "z", "xyz"),
                   help="the protocol (the plane's x, y, xy; a volume's also z, xyz); default: "
                   "the config's")  # fmt: skip
    p.add_argument("--config", default=None, help="env preset or YAML (default: the built-in)")
    p.add_argument(
        "--tolerance-um",
        type=float,
        default=None,
        help="success radius ξ in µm (default: the config's task.tolerance_um, 30); with "
        "--publish it writes the eval_xi_<ξ>um block instead of the default ones",
    )
    p.add_argument("--nominal-only", action="store_true", help="skip the randomized condition")
    p.add_argument(
        "--per-sample",
        action="store_true",
        help="nominal, then the randomized condition held to each sample preset in turn; with "
        "--publish it writes the eval_samples block",
    )
    p.add_argument("--out", default="reports/eval", help="report folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_publish(p)
    p.set_defaults(handler=_evaluate)


def _claim(args: argparse.Namespace) -> int:
    from ctr_oct_env.agents.export import (
        CLAIM_EPISODES,
        export_model,
        rerecord_check,
        write_claims,
    )
    from ctr_oct_env.agents.loading import MODELS_DIR, SHIPPED

    folder = MODELS_DIR / SHIPPED[args.model] if args.model in SHIPPED else Path(args.model)
    refusal = None
    if args.model in SHIPPED or folder.resolve().parent == MODELS_DIR.resolve():
        refusal = f"{folder} is a shipped model: rewriting its meta.json needs --force"
    elif args.episodes < CLAIM_EPISODES and not args.check_only:
        refusal = (f"--episodes {args.episodes} is fewer than the protocol's {CLAIM_EPISODES}: "
                   "a claim that short needs --force")  # fmt: skip
    if refusal and not args.force:
        print(f"ctr-oct claim: {refusal}", file=sys.stderr)
        return 2
    if args.check_only:
        if args.run is not None:
            print("ctr-oct claim: --check-only re-records a model's check; it takes no "
                  "--from-run", file=sys.stderr)  # fmt: skip
            return 2
        check = rerecord_check(folder)
        print(f"{folder}/meta.json check re-recorded on {check['recorded_on']['cpu']}: "
              f"{sum(check['success'])}/{len(check['seeds'])} reached, steps {check['steps']}")
        return 0
    if args.run is not None:
        folder = export_model(args.run, folder)
        print(f"exported {args.run} to {folder}/")
    claimed = write_claims(folder, episodes=args.episodes)
    keys = ("success_rate", "success_rate_randomized", "final_error_median_um")
    print(f"{folder}/meta.json claimed: " + ", ".join(f"{k} {claimed[k]:.3g}" for k in keys))
    return 0


def _add_claim(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "claim",
        help="measure a model's held-out figures and write them into its meta.json "
        "(with --from-run: export a training run into the model folder first)",
        description=_takes(
            "Measure a model's held-out figures (the protocol of ctr-oct evaluate, nominal and "
            "randomized) and write them into its meta.json; with --from-run, export a training "
            "run into the model folder first.",
            "a few minutes with the default episodes on a 2-core machine (the pixel agents: "
            "longer)",
        ),
    )
    p.add_argument(
        "model", help="shipped name (ppo, sac, pixel, tolerance, finish, residual; 3-D: sac3d, "
        "ppo3d, pixel3d) or model folder"
    )
    p.add_argument("--from-run", dest="run", default=None, help="run folder of ctr-oct train")
    p.add_argument("--episodes", type=int, default=100, help="held-out episodes per condition")
    p.add_argument(
        "--force",
        action="store_true",
        help="write over a shipped model's meta.json, or claim with fewer than 100 episodes",
    )
    p.add_argument(
        "--check-only",
        action="store_true",
        help="record only the check episodes again (closed loop, every action, on this machine); "
        "the claimed figures stay",
    )
    p.set_defaults(handler=_claim)


def _report(args: argparse.Namespace) -> int:
    from ctr_oct_env import fingerprint, publish

    if args.fingerprints:
        current, recorded = fingerprint.fingerprints(), fingerprint.recorded()
        for env_id, value in current.items():
            was = recorded.get(env_id)
            print(f"{env_id}: {value}" + ("" if value == was else f" (recorded: {was})"))
        if args.write:
            print(f"wrote {fingerprint.write(current)}")
        return 0 if args.write or current == recorded else 1
    if args.write:
        print("ctr-oct report: --write goes with --fingerprints", file=sys.stderr)
        return 2
    root = Path(args.root)
    if args.check:
        from ctr_oct_env.agents.finish import versions

        found = publish.stale(root / publish.RESULTS_DIR, versions())
        for name, why in found.items():
            print(f"{publish.RESULTS_DIR / name}.md: {why}")
        print(f"{len(found)} stale result file(s)" if found else "no stale result files")
        return 1 if found else 0
    docs = publish.documents(root)
    if not docs:
        raise FileNotFoundError(f"no README.md or docs/*.md under {root}")
    changed = publish.refresh(docs, root / publish.RESULTS_DIR)
    names = ", ".join(str(p.relative_to(root)) for p in changed) or "nothing (already current)"
    print(f"refreshed result blocks: {names}")
    return 0


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="copy the published result files (docs/results/*.md) into the README and docs",
        description=_takes(
            "Copy the published result files (docs/results/*.md) into the result blocks of the "
            "README and docs/*.md.",
            "a second",
        ),
    )
    p.add_argument("--root", default=".", help="repository root (default: the current folder)")
    p.add_argument(
        "--fingerprints",
        action="store_true",
        help="instead: each id's behavioural fingerprint (a hash of a fixed rollout, "
        "ctr_oct_env.fingerprint) against the recorded one; exit 1 if any differs",
    )
    p.add_argument(
        "--write", action="store_true", help="with --fingerprints: record the current ones"
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="instead: list the result files measured on another simulator than the current "
        "one (their fingerprints differ); exit 1 if there is any",
    )
    p.set_defaults(handler=_report)


def _add_ray(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--address",
        default=None,
        help="an existing Ray cluster (default: RAY_ADDRESS, else a local Ray on 127.0.0.1)",
    )
    p.add_argument("--cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")


def _benchmark(args: argparse.Namespace) -> int:
    from ctr_oct_env.agents import benchmark as bm

    spec = bm.load_spec(
        args.spec, seeds=args.seeds, timesteps=args.timesteps, episodes=args.episodes
    )
    reduced = args.seeds is not None or args.timesteps is not None or args.episodes is not None
    if args.publish and (reduced or args.spec not in bm.shipped_specs()):
        raise ValueError("--publish takes a shipped spec as it is (no spec file, --seeds, ...)")
    out = args.out or ("reports/benchmark" if spec.name == bm.DEFAULT_SPEC
                       else f"reports/benchmark_{spec.name}")  # fmt: skip
    outcome = bm.benchmark(
        spec, out=out, address=args.address, cpus=args.cpus, cpus_per_run=args.cpus_per_run
    )
    command = "ctr-oct benchmark" + ("".join(
        f" --{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in (("spec", args.spec), ("seeds", args.seeds), ("timesteps", args.timesteps),
                     ("episodes", args.episodes))
        if v is not None and not (k == "spec" and v == bm.DEFAULT_SPEC)
    ))  # fmt: skip
    md, agg = bm.write_outputs(outcome, command + (" --publish" if args.publish else ""))
    print(md)
    print(f"report written to {outcome.out}/report.md")
    if args.publish:
        bm.publish_results(agg, outcome, command + " --publish", Path(args.publish))
        print(f"published the benchmark fragments to {args.publish}/")
    if outcome.failed:
        ids = ", ".join(f["id"] for f in outcome.failed)
        print(f"ctr-oct benchmark: {len(outcome.failed)} run(s) failed twice: {ids} (see the "
              "report's failed-runs table)", file=sys.stderr)  # fmt: skip
        return 1
    return 0


def _add_benchmark(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "benchmark",
        help="train and evaluate every run of a spec on Ray; rliable aggregates across seeds",
        description=_takes(
            "Agents x seeds x tasks of a benchmark spec, each trained as ctr-oct train does and "
            "evaluated on the held-out seeds, as Ray tasks; finished runs are skipped, a failed "
            "run is retried once. Aggregates across runs with rliable.",
            "hours with the default spec on a 2-core machine (every run trains); --timesteps and "
            "--seeds make a short one",
        ),
    )
    p.add_argument("--spec", default="default", help="shipped spec (default, pixels) or YAML")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="override the seeds")
    p.add_argument("--timesteps", type=int, default=None, help="override every n_timesteps")
    p.add_argument("--episodes", type=int, default=None, help="override held-out episodes")
    p.add_argument("--out", default=None, help="output folder (resumable) (default: "
                   "reports/benchmark, reports/benchmark_SPEC for another spec)")
    p.add_argument(
        "--cpus-per-run", type=int, default=None, help="CPUs a run reserves (default: n_envs)"
    )
    _add_ray(p)
    _add_publish(p)
    p.set_defaults(handler=_benchmark)


def _sweep(args: argparse.Namespace) -> int:
    from ctr_oct_env.agents.sweep import sweep

    options = [("env", args.env if args.env not in (None, "CTROCT-Coords-v1") else None),
               ("trials", args.trials), ("episodes", args.episodes), ("rungs", args.rungs),
               ("timesteps", args.timesteps), ("task", args.task), ("seed", args.seed),
               ("cpus", args.cpus)]  # fmt: skip
    command = f"ctr-oct sweep {args.target}" + "".join(
        f" --{k} {v}" for k, v in options if v is not None
    )
    try:
        result = sweep(
            args.target,
            env_id=args.env,
            trials=args.trials,
            episodes=args.episodes,
            rungs=args.rungs,
            timesteps=args.timesteps,
            task=args.task,
            out=args.out,
            address=args.address,
            cpus=args.cpus,
            seed=args.seed,
            command=command,
        )
    except RuntimeError as err:  # every trial failed: not bad input, a failed sweep
        print(f"ctr-oct sweep: {err}", file=sys.stderr)
        return 1
    m = result.best_metrics
    print(
        f"best of {len(result.trials)} trials: objective {m['objective']:.4f} (success "
        f"{100 * m['success_rate']:.1f} %, {m['iterations_mean']:.1f} iterations, "
        f"{m['episodes']:.0f} tuning episodes) in {result.wall_clock_s:.0f} s"
    )
    print(f"best config written to {result.best_yaml}")
    return 0


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    from ctr_oct_env.agents.sweep import TARGETS

    p = sub.add_parser(
        "sweep",
        help="tune an agent's hyperparameters or the servo: Ray Tune, Optuna, ASHA",
        description=_takes(
            "Ray Tune with an Optuna search and ASHA early stopping, scored on tuning seeds "
            "(500000, ...; never the held-out ones). Writes best.yaml: an rl-zoo3 config (agents) "
            "or the servo's parameters in the format of configs/servo_tuned.yaml "
            "(servo3d: configs/servo3d_tuned.yaml).",
            "tens of minutes (the servo) to hours (an agent: every trial trains) with the "
            "defaults on a 2-core machine",
        ),
    )
    p.add_argument("target", choices=TARGETS, help="servo, servo3d (the 3-D servo) or an algorithm")
    p.add_argument("--env", default=None, help="env id (default: CTROCT-Coords-v1; servo: Coords "
                   "only; servo3d: CTROCT3D-Coords-v1)")  # fmt: skip
    p.add_argument("--trials", type=int, default=32, help="Optuna samples")
    p.add_argument("--episodes", type=int, default=100, help="tuning episodes per score")
    p.add_argument("--rungs", type=int, default=4, help="ASHA rungs (scores per trial)")
    p.add_argument("--timesteps", type=int, default=None, help="agents: timesteps per trial")
    p.add_argument("--task", default=None, choices=("x", "y", "xy"), help="default: the config's")
    p.add_argument("--seed", type=int, default=0, help="Optuna sampler seed")
    p.add_argument("--out", default=None, help="output folder (default: runs/sweep_TARGET)")
    _add_ray(p)
    p.set_defaults(handler=_sweep)


def _bridge_sim(args: argparse.Namespace) -> int:
    from ctr_oct_env.bench.bridge import bench_config, serve
    from ctr_oct_env.bridge import FaultConfig, SimBenchConfig

    imaging_port = args.imaging_port
    if imaging_port is None:  # the robot's port + 1 (0: any free port for both)
        imaging_port = args.port + 1 if args.port else 0
    config = SimBenchConfig(
        env=bench_config(args.env, args.config),
        frame_rate_hz=args.frame_rate,
        seed=args.seed,
        host=args.host,
        robot_port=args.port,
        imaging_port=imaging_port,
        faults=FaultConfig(loss=args.loss, jitter_ms=args.jitter_ms, seed=args.seed),
    )
    return serve(config, episodes=args.episodes, duration_s=args.duration)


def _bridge_run(args: argparse.Namespace) -> int:
    from ctr_oct_env.bench.bridge import bench_config, load_policy, policy_env, run_on_bench
    from ctr_oct_env.bridge import Controller, FaultConfig, parse_udp_url

    robot = parse_udp_url(args.bench)
    imaging = parse_udp_url(args.imaging) if args.imaging else (robot[0], robot[1] + 1)
    config = bench_config(policy_env(args.policy), args.config)
    volume = config.sim.volume is not None
    height, width = config.sim.imaging.shape
    if len(args.target) != (3 if volume else 2):
        want = "X Y Z (px, px, µm out of the plane)" if volume else "X Y (px)"
        raise ValueError(f"--target {' '.join(map(str, args.target))}: policy "
                         f"{args.policy!r} acts in the {'volume' if volume else 'plane'}: "
                         f"give {want}")  # fmt: skip
    x, y = args.target[:2]
    if not (0 <= x < width and 0 <= y < height):
        raise ValueError(f"--target {x:g} {y:g} is outside the {width} × {height} px B-scan")
    if volume and args.bench_log:
        raise ValueError("--bench-log: a calibration log holds the plane's task joints "
                         "(docs/calibration.md); a volume episode's iterations are in --log")
    target = (x, y, args.target[2] * 1e-6) if volume else (x, y)
    policy, env_id = load_policy(args.policy, config)
    faults = FaultConfig(loss=args.loss, jitter_ms=args.jitter_ms, seed=args.episode)
    controller = Controller(policy, env_id, config, robot, imaging, faults=faults, host=args.bind)
    log = Path(args.log or f"reports/bridge/{Path(args.policy).name}_episode{args.episode}.csv")
    try:
        ep = run_on_bench(controller, args.episode, target, log, progress=not args.no_progress)
    finally:
        controller.close()
    if ep.reason == "bench_unavailable":
        print(f"ctr-oct bridge run: no bench answered ({ep.error}). Is `ctr-oct bridge sim` or "
              "the bench running there? No episode ran; no iteration log written.",
              file=sys.stderr)  # fmt: skip
        return 1
    tracked = (f"tracked error {ep.final_tracked_error_um:.1f} µm" if ep.records
               else "no measurement received")  # fmt: skip
    print(
        f"episode {ep.episode} ended: {ep.reason} after {ep.iterations} iterations, {tracked}, "
        f"{ep.wall_s:.1f} s"
        + ("" if ep.stopped else " (STOP not confirmed by both nodes)")
        + (f"; {ep.error}" if ep.error else "")
    )
    print(f"iteration log: {log}" if ep.records else "no iteration log (no iteration)")
    if args.bench_log and len(ep.records) > 1:
        from ctr_oct_env.calibration import from_bridge_records, write_bench_log

        bench = from_bridge_records(ep.records, config.sim.imaging.pixel_size_um)
        print(f"bench log (docs/calibration.md): {write_bench_log(args.bench_log, bench)}")
    return 0 if ep.reason == "reached" else 1


def _add_bridge(sub: argparse._SubParsersAction) -> None:
    from ctr_oct_env.registration import PLANE_IDS, VOLUME_IDS

    bench_ids = PLANE_IDS + VOLUME_IDS
    p = sub.add_parser(
        "bridge",
        help="run a policy against a bench over UDP, or start the simulated bench",
        description=_takes(
            "The bench bridge (docs/bridge.md): `bridge sim` starts the simulated robot and "
            "imaging nodes, `bridge run` runs one episode of a policy against a bench.",
            "as long as it is left running (`bridge sim`: until Ctrl-C, --episodes or "
            "--duration) or one episode (`bridge run`: seconds to a minute)",
        ),
    )
    modes = p.add_subparsers(dest="mode", required=True)
    sim = modes.add_parser(
        "sim",
        help="the simulated bench: robot and imaging node processes",
        description=_takes(
            "The simulated bench: the simulator split into a robot node and an imaging node, "
            "each a process answering on UDP.",
            "until Ctrl-C, --episodes or --duration",
        ),
    )
    sim.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1)")
    sim.add_argument("--port", type=int, default=5600, help="robot node port (0: any free one)")
    sim.add_argument("--imaging-port", type=int, default=None, help="default: --port + 1")
    sim.add_argument("--frame-rate", type=float, default=25.0,
                     help="B-scans per second (default 25, the device's); 0: one per stage move")
    sim.add_argument("--seed", type=int, default=0, help="episode e starts as env seed SEED + e")
    sim.add_argument("--episodes", type=int, default=None, help="exit after this many episodes")
    sim.add_argument("--env", default="CTROCT-Coords-v1", metavar="ID", choices=bench_ids,
                     help="the id whose simulator it runs (a CTROCT3D id: a C-scan bench): "
                     + ", ".join(bench_ids))  # fmt: skip
    sim.add_argument("--duration", type=float, default=None, help="exit after this many s")
    run = modes.add_parser(
        "run",
        help="one episode of a policy against a bench (exit 0 if it reached the target)",
        description=_takes(
            "One episode of a policy against a bench (real or `ctr-oct bridge sim`) over UDP, "
            "a CSV row per iteration; exit 0 if it reached the target.",
            "seconds to a minute; a bench that does not answer is given up after a few seconds",
        ),
    )
    run.add_argument("--policy", required=True,
                     help="servo, servo-broyden, ..., ppo, sac, pixel or a model folder / zip")
    run.add_argument("--bench", required=True, help="robot node, udp://HOST:PORT")
    run.add_argument("--imaging", default=None, help="imaging node (default: bench port + 1)")
    run.add_argument("--target", type=float, nargs="+", required=True, metavar="X Y [Z]",
                     help="target in the B-scan, px (x: column, y: row); a volume policy's "
                     "also Z, µm out of the plane")
    run.add_argument("--episode", type=int, default=0, help="episode number (default 0)")
    run.add_argument("--bind", default="127.0.0.1", help="controller address (default: 127.0.0.1)")
    run.add_argument("--log", default=None, help="per-iteration CSV (default: reports/bridge/)")
    run.add_argument("--bench-log", default=None, metavar="PATH",
                     help="also write the iterations as a bench log for ctr-oct calibrate")
    run.add_argument("--no-progress", action="store_true", help="no progress line")
    for q in (sim, run):
        q.add_argument("--config", default=None, help="env preset or YAML (default: the built-in)")
        q.add_argument("--loss", type=float, default=0.0, help="fault layer: datagram loss 0-1")
        q.add_argument("--jitter-ms", type=float, default=0.0, help="fault layer: delay U(0, this)")
    sim.set_defaults(handler=_bridge_sim)
    run.set_defaults(handler=_bridge_run)


def _add_cards(sub: argparse._SubParsersAction) -> None:
    def cards(args: argparse.Namespace) -> int:
        from ctr_oct_env.agents.model_card import main

        return main(check=args.check)

    p = sub.add_parser(
        "cards",
        help="write each shipped model folder's README.md (its model card) from its meta.json",
        description="Model cards of ctr_oct_env/models/*/: what the model observes, how it was "
        "trained, its claimed figures and how to load it, generated from meta.json (run it "
        "after ctr-oct claim). Takes a second or two.",
    )
    p.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if a card is out of date"
    )
    p.set_defaults(handler=cards)


def _add_dataset(sub: argparse._SubParsersAction) -> None:
    bc_epochs = 20

    def dataset(args: argparse.Namespace) -> int:
        from ctr_oct_env.agents import bc
        from ctr_oct_env.agents import dataset as ds

        if args.bc is None and args.bc_epochs != bc_epochs:
            raise ValueError("--bc-epochs needs --bc FOLDER")
        recorded = ds.record(args.policy, args.episodes, args.out, env_id=args.env,
                             dataset_id=args.dataset_id, max_episode_steps=args.max_episode_steps,
                             say=lambda line: print(line, file=sys.stderr, flush=True))  # fmt: skip
        meta = ds.metadata(recorded)
        print(f"dataset {meta['dataset_id']} written to {args.out}: {meta['total_episodes']} "
              f"episodes of {meta['policy']} on {meta['env_id']}, success rate "
              f"{meta['success_rate']:.2f} (MINARI_DATASETS_PATH={args.out} loads it)")  # fmt: skip
        if args.bc is not None:
            folder = bc.train(recorded, epochs=args.bc_epochs).save(args.bc)
            print(f"behaviour-cloning policy written to {folder} (ctr_oct_env.agents.bc.BCPolicy)")
        return 0

    p = sub.add_parser(
        "dataset",
        help="record a policy's episodes as a Minari dataset (imitation, offline RL)",
        description=_takes(
            "Record episodes of a policy (a servo variant, a shipped agent or a model folder) on "
            "the validation seeds as a local Minari dataset, with the policy, env id, seeds and "
            "success rate in its metadata; optionally train a behaviour-cloning policy on it. "
            'Needs the "data" extra (pip install -e ".[data]"). Loading a model file unpickles '
            "it (runs code): trusted files only.",
            "about as long as evaluating the policy on as many episodes (a minute or a few "
            "more on the first run, the kernels compile), and seconds for --bc",
        ),
    )
    p.add_argument("--policy", required=True, help="servo, servo-tuned, ..., ppo, sac, pixel or "
                   "a model folder / zip")  # fmt: skip
    p.add_argument("--env", default=None,
                   help="env id to record on (default: the one the policy observes)")  # fmt: skip
    p.add_argument("--episodes", type=int, default=100,
                   help="episodes, on validation seeds 2000000, 2000001, ...")  # fmt: skip
    p.add_argument("--out", default="datasets", help="datasets folder (MINARI_DATASETS_PATH)")
    p.add_argument("--dataset-id", default=None,
                   help="Minari id (default: ctroct/<env>/<policy>-v0)")  # fmt: skip
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="time limit per episode (default: the env's)")  # fmt: skip
    p.add_argument("--bc", default=None, metavar="FOLDER",
                   help="train a behaviour-cloning policy on it, save it here")  # fmt: skip
    p.add_argument("--bc-epochs", type=int, default=bc_epochs,
                   help="training passes over the dataset for --bc")  # fmt: skip
    p.set_defaults(handler=dataset)


def _calibrate(args: argparse.Namespace) -> int:
    from ctr_oct_env import calibration as cal
    from ctr_oct_env.calibration.outputs import write_outputs
    from ctr_oct_env.envs import EnvConfig

    prior = EnvConfig.from_any(args.config)
    if args.simulate:
        truth = cal.perturbed_config(prior.sim)
        log = cal.simulate_log(truth, args.iterations, seed=args.seed, lost_fraction=args.lost,
                               outlier_fraction=args.outliers)  # fmt: skip
        path = cal.write_bench_log(args.simulate, log, note="simulated by ctr-oct calibrate "
                                   "--simulate from calibration.perturbed_config")  # fmt: skip
        print(f"simulated log: {path} ({len(log)} iterations, {int(log.lost.sum())} lost)")
        if args.log is None:
            return 0
    if args.log is None:
        raise ValueError("give a LOG to fit, or --simulate OUT.csv to write a test log")
    log = cal.read_log(args.log, prior.sim.imaging.pixel_size_um)
    result = cal.fit_log(log, prior.sim, n_fit=args.fit_rows, loss=args.loss,
                         f_scale_um=args.f_scale, say=print)  # fmt: skip
    paths = write_outputs(result, prior, args.out, source=str(args.log))
    print(result.report())
    print(f"wrote {paths['calibrated']} (gym.make(id, config=...)), {paths['randomized']} "
          f"and {paths['report']}")
    return 0


def _add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit the simulator's robot, probe and stages to a bench log",
        description=_takes(
            "Fit the robot (precurvatures, transmissions, stiffness ratio, home offsets), the "
            "probe pose and the stages' play to a bench log by robust least squares over the "
            "compliant model (docs/calibration.md); writes an EnvConfig preset of the "
            "calibrated bench and one with randomization ranges from the fit's uncertainty, "
            "and prints the residuals, each parameter ± σ and what the log cannot identify. "
            "--simulate OUT.csv writes a test log from a perturbed robot first.",
            "about 15-30 s for a log of 300 iterations (--simulate: a second or two)",
        ),
    )
    p.add_argument("log", nargs="?", default=None,
                   help="bench log, plain CSV or bridge iteration log to fit")  # fmt: skip
    p.add_argument("--out", default="reports/calibration", help="output folder")
    p.add_argument("--config", default=None, help="prior: env preset or YAML (default: built-in)")
    p.add_argument("--fit-rows", type=int, default=None,
                   help="fit the first N rows, report the rest as held out (default: all)")
    p.add_argument("--loss", default="soft_l1", choices=("soft_l1", "huber", "cauchy", "linear"),
                   help="robust loss of scipy.optimize.least_squares")
    p.add_argument("--f-scale", type=float, default=5.0, help="robust loss scale, µm")
    p.add_argument("--simulate", default=None, metavar="OUT.csv",
                   help="write a simulated bench log of a perturbed robot here")
    p.add_argument("--iterations", type=int, default=400, help="--simulate: iterations")
    p.add_argument("--seed", type=int, default=0, help="--simulate: random walk and noise seed")
    p.add_argument("--lost", type=float, default=0.0, help="--simulate: fraction flagged lost")
    p.add_argument("--outliers", type=float, default=0.0,
                   help="--simulate: fraction of false matches (not flagged)")
    p.set_defaults(handler=_calibrate)


SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_bench,
    _add_render,
    _add_servo,
    _add_train,
    _add_evaluate,
    _add_claim,
    _add_report,
    _add_cards,
    _add_benchmark,
    _add_sweep,
    _add_bridge,
    _add_dataset,
    _add_calibrate,
]


def build_parser() -> argparse.ArgumentParser:
    from ctr_oct_env import __version__

    parser = Parser(
        prog="ctr-oct",
        description="OCT-guided concentric tube robot simulator and toolkit. The first command "
        "that steps an env compiles the simulator's kernels (a minute or a few, once: numba "
        "caches them); `ctr-oct COMMAND --help` says what each command takes.",
    )
    parser.add_argument("--version", action="version", version=f"ctr-oct-env {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"ctr-oct {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
