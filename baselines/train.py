"""Train an SB3 policy (PPO or SAC) on a quadmanip task, in-process or over gRPC.

    python -m baselines.train --algo ppo --task Reach-v1 --action-mode dob \\
        --num-envs 16 --timesteps 3000000 --out runs/reach-ppo [--remote 127.0.0.1:50051]

Writes into ``--out``: ``model.zip`` (and ``vecnormalize.pkl`` when observations are
normalised), ``config.json`` (every argument, the hyperparameters used, the env spec and the
package versions), ``checkpoints/`` every ``--checkpoint-every`` steps, TensorBoard logs in
``tb/`` and ``train_summary.json`` (steps, wall time, throughput). ``--resume`` continues the
run in ``--out`` from its latest model or checkpoint up to ``--timesteps`` in total.
``--time-budget-min`` stops cleanly (and saves) when the wall-clock budget is used up.
``learning_curve.csv`` and ``learning_curve.png`` hold the policy's held-out success and
steady-state error every ``--eval-every`` env steps (``baselines/curve.py``).

A recipe's ``curriculum`` (a list of ``{at = STEPS, env = {...}}`` tables) changes the training
env during the run: at ``at`` env steps the env is rebuilt with the configuration so far and
``env`` merged in (nested tables recursively), keeping the observation-normalisation
statistics, the model and its optimiser. Each stage trains as if the run had stopped at the
next stage's ``at`` and been resumed (``--resume --timesteps``) with that configuration: a
``lin_X`` schedule reaches 0 at the end of a stage and the next stage starts it again at the
fraction of the whole run still to go. ``config.json`` records every stage's configuration
(``env_config`` is the last one, the policy's); ``train_summary.json`` what each stage ran
on, as the env reported it.

``[ppo.default]`` of ``hyperparams.toml`` is plain SB3 PPO from scratch with the env's bounded
``precision`` reward; ``--variant imitation`` on ``Reach-v1`` in ``dob`` mode is the recipe of
``models/reach-dob``: a DAgger warm start (``bc.py``), a critic warm-up, then PPO with the
kickstarting teacher term (``kickstart.py``). The learning curve runs in-process on this
machine even when training runs on a server (``--remote``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import re
import sys
import time
from pathlib import Path
from typing import Any

from .common import (
    ACTION_MODES,
    ALGOS,
    HYPERPARAMS,
    UsageError,
    action_mode,
    cli_main,
    json_object,
    load_hyperparams,
    task_name,
    versions,
    write_json,
)

PROG = "python -m baselines.train"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", default="ppo", help=f"one of {', '.join(ALGOS)}")
    ap.add_argument("--task", default="Reach-v1", help="Gymnasium id (quadmanip/Reach-v1) or short id (Reach-v1)")
    ap.add_argument("--action-mode", default="dob", help=f"one of {', '.join(ACTION_MODES)}")
    ap.add_argument("--num-envs", type=int, default=None, help="parallel envs (default: hyperparams)")
    ap.add_argument("--timesteps", type=int, default=None, help="total env steps (default: hyperparams)")
    ap.add_argument("--time-budget-min", type=float, default=None, help="stop and save after this many minutes")
    ap.add_argument("--remote", default=None, metavar="ADDR", help="train on a quadmanip-server at ADDR (host:port)")
    ap.add_argument("--token", default=None, help="bearer token for --remote (default: $QUADMANIP_TOKEN)")
    ap.add_argument("--out", required=True, type=Path, help="run directory, e.g. runs/NAME")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--variant",
        default=None,
        help='another shipped recipe for the task and mode (hyperparams [algo."Task".mode.variants.NAME])',
    )
    ap.add_argument("--hyperparams", type=Path, default=HYPERPARAMS, help="TOML file of hyperparameters")
    ap.add_argument("--checkpoint-every", type=int, default=250_000, help="env steps between checkpoints")
    ap.add_argument("--resume", action="store_true", help="continue the run in --out")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument(
        "--eval-every",
        type=int,
        default=250_000,
        help="env steps between learning-curve points on held-out episodes (0: none); see baselines/curve.py",
    )
    ap.add_argument("--eval-episodes", type=int, default=50, help="held-out episodes per learning-curve point")
    ap.add_argument(
        "--eval-seed", type=int, default=1, help="seed of the learning curve's held-out episodes (benchmark: 0)"
    )
    ap.add_argument(
        "--keep-best",
        action="store_true",
        help="save the best learning-curve point's policy to OUT/best (needs --eval-every > 0)",
    )
    ap.add_argument("--set", default="{}", help="env configuration overrides as a JSON object")
    ap.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch CPU threads outside PPO/SAC's gradient updates: the per-step policy calls of the "
        "rollouts and the learning curve (default 1: faster than 2 for these small networks on 2 cores)",
    )
    ap.add_argument(
        "--update-threads",
        type=int,
        default=None,
        help="torch CPU threads for the gradient updates (default: the recipe's `update_threads`, else 1); "
        "the trained bits depend on it",
    )
    return ap.parse_args(argv)


def latest_model(out: Path) -> tuple[Path, Path | None] | None:
    """The newest of ``model.zip`` and ``checkpoints/model_<steps>_steps.zip`` with its
    VecNormalize statistics (if any)."""
    cands: list[tuple[int, int, Path, Path | None]] = []  # (steps, final model first on ties, …)
    ck = out / "checkpoints"
    if ck.is_dir():
        for p in ck.glob("model_*_steps.zip"):
            m = re.fullmatch(r"model_(\d+)_steps\.zip", p.name)
            if m:
                vn = ck / f"model_vecnormalize_{m.group(1)}_steps.pkl"
                cands.append((int(m.group(1)), 0, p, vn if vn.exists() else None))
    final = out / "model.zip"
    if final.exists():
        summary = out / "train_summary.json"
        steps = int(json.loads(summary.read_text()).get("num_timesteps", 0)) if summary.exists() else 1 << 62
        vn = out / "vecnormalize.pkl"
        cands.append((steps, 1, final, vn if vn.exists() else None))
    if not cands:
        return None
    _, _, p, vn = max(cands, key=lambda c: (c[0], c[1]))
    return p, vn


# Hyperparameters that may be given as "lin_X": decaying linearly from X to 0 over the run
# (rl-baselines3-zoo's spelling).
SCHEDULED = ("learning_rate", "clip_range")


def schedule(name: str, value: Any) -> Any:
    """``value``, or for ``"lin_X"`` SB3's schedule ``progress_remaining ↦ X·progress_remaining``."""
    if not isinstance(value, str):
        return value
    try:
        start = float(value.removeprefix("lin_")) if value.startswith("lin_") else math.nan
    except ValueError:
        start = math.nan
    if not (math.isfinite(start) and start > 0):
        raise UsageError(f"--hyperparams: `{name}`: expected a number or 'lin_X' with X > 0, got {value!r}")
    return lambda progress_remaining: start * progress_remaining


def parse_curriculum(raw: Any, timesteps: int) -> list[dict[str, Any]]:
    """The recipe's ``curriculum`` as ``[{"at": int, "env": dict}]``, checked: each stage a
    table of ``at`` (env steps, increasing, inside the run) and ``env`` (an env-configuration
    table)."""
    if not isinstance(raw, list):
        raise UsageError(f"--hyperparams: `curriculum` must be a list of {{at, env}} tables, got {raw!r}")
    stages: list[dict[str, Any]] = []
    last = 0
    for i, st in enumerate(raw):
        where = f"--hyperparams: curriculum[{i}]"
        if not isinstance(st, dict) or set(st) != {"at", "env"}:
            got = sorted(st) if isinstance(st, dict) else repr(st)
            raise UsageError(f"{where}: expected a table with the keys at, env; got {got}")
        at, env = st["at"], st["env"]
        if isinstance(at, bool) or not isinstance(at, int) or not last < at < timesteps:
            raise UsageError(
                f"{where}: `at` must be an integer step count after the previous stage's ({last}) "
                f"and before the run's end ({timesteps}), got {at!r}"
            )
        if not isinstance(env, dict):
            raise UsageError(f"{where}: `env` must be a table of env settings, got {env!r}")
        if env.get("seed_stream", "train") != "train":
            raise UsageError(f"{where}: seed_stream: training draws from the 'train' stream")
        stages.append({"at": at, "env": env})
        last = at
    return stages


def make_env(
    args: argparse.Namespace, task: str, mode: str, num_envs: int, env_cfg: dict[str, Any], stagger: str | None
):
    if args.remote:
        from quadmanip.remote import make_sb3_vec_env as remote_vec

        token = args.token or os.environ.get("QUADMANIP_TOKEN")
        return remote_vec(
            args.remote,
            task,
            num_envs=num_envs,
            action_mode=mode,
            seed=args.seed,
            token=token,
            stagger=stagger,
            **env_cfg,
        )
    from quadmanip.sb3 import make_vec_env

    # One env thread: the batch step is ~1 % of the time, torch uses the cores.
    return make_vec_env(
        task, num_envs=num_envs, action_mode=mode, seed=args.seed, threads=1, stagger=stagger, **env_cfg
    )


def main(argv: list[str] | None = None) -> int:
    return cli_main(PROG, parse_args, run, argv)


def run(args: argparse.Namespace) -> int:
    task = task_name(args.task)
    mode = action_mode(args.action_mode)
    hp = load_hyperparams(args.algo, task, mode, args.hyperparams, variant=args.variant)
    cli_env = json_object("--set", args.set)
    hp_envs, hp_steps = hp.pop("num_envs", 16), hp.pop("timesteps", 1_000_000)
    num_envs = int(args.num_envs if args.num_envs is not None else hp_envs)
    timesteps = int(args.timesteps if args.timesteps is not None else hp_steps)
    normalize = bool(hp.pop("normalize", True))
    stagger = hp.pop("stagger", None)
    norm_reward = bool(hp.pop("norm_reward", True))
    passthrough = hp.pop("normalize_passthrough", [])
    critic_only = hp.pop("critic_only", [])
    hp_update_threads = hp.pop("update_threads", 1)
    update_threads = args.update_threads if args.update_threads is not None else hp_update_threads
    if not isinstance(update_threads, int) or isinstance(update_threads, bool) or update_threads < 1:
        where = "--update-threads" if args.update_threads is not None else "--hyperparams: update_threads"
        raise UsageError(f"{where}: must be an integer >= 1, got {update_threads!r}")
    env_cfg = {**hp.pop("env", {}), **cli_env}
    if env_cfg.get("seed_stream", "train") != "train":
        raise UsageError(
            "--set: seed_stream: training draws from the 'train' stream; 'eval' is held out for "
            "baselines.evaluate and baselines.benchmark"
        )
    if num_envs < 1:
        raise UsageError(f"--num-envs: must be >= 1, got {num_envs}")
    if timesteps < 1:
        raise UsageError(f"--timesteps: must be >= 1, got {timesteps}")
    curriculum = parse_curriculum(hp.pop("curriculum", []), timesteps)
    from .policies import deep_merge

    # stage_cfgs[k]: the env configuration of stage k (0: before the first `at`).
    stage_cfgs = [env_cfg]
    for st in curriculum:
        stage_cfgs.append(deep_merge(stage_cfgs[-1], st["env"]))
    if args.checkpoint_every < 1:
        raise UsageError(f"--checkpoint-every: must be >= 1, got {args.checkpoint_every}")
    if args.eval_every < 0:
        raise UsageError(f"--eval-every: must be >= 0 (0: no learning curve), got {args.eval_every}")
    if not 1 <= args.eval_episodes <= 10_000:
        raise UsageError(f"--eval-episodes: must be in 1..=10000, got {args.eval_episodes}")
    if args.eval_seed < 0:
        raise UsageError(f"--eval-seed: must be >= 0, got {args.eval_seed}")
    if args.keep_best and args.eval_every == 0:
        raise UsageError("--keep-best: needs the learning curve (--eval-every > 0)")
    out: Path = args.out
    resume_from = None
    if args.resume:
        resume_from = latest_model(out)
        if resume_from is None:
            raise UsageError(f"--resume: no model.zip or checkpoint in {out}")
    elif (out / "model.zip").exists():
        raise UsageError(f"--out: {out} already holds a trained model (use --resume to continue it, or another --out)")
    elif latest_model(out) is not None or (out / "learning_curve.csv").exists() or (out / "best").exists():
        # A stopped run: a fresh one would append to its learning curve, measure its best point
        # against the old run's and leave the old checkpoints for a later --resume to pick.
        raise UsageError(
            f"--out: {out} holds a stopped run's checkpoints or learning curve (use --resume to continue it, or another --out)"
        )

    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    if args.torch_threads < 1:
        raise UsageError(f"--torch-threads: must be >= 1, got {args.torch_threads}")
    torch.set_num_threads(args.torch_threads)
    algo_cls = {"ppo": PPO, "sac": SAC}[args.algo]
    shaping = hp.pop("shaping", None)
    bc = hp.pop("bc", None)
    kickstart = hp.pop("kickstart", None)
    if resume_from is not None and (out / "config.json").exists():
        # A resumed run continues the algorithm it was trained with (its hyperparameters
        # come from the saved model, not from --hyperparams).
        kickstart = json.loads((out / "config.json").read_text()).get("kickstart")
    if kickstart is not None:
        if args.algo != "ppo":
            raise UsageError("--hyperparams: the `kickstart` teacher term is implemented for ppo only")
        if not isinstance(kickstart, dict) or set(kickstart) - {"coef", "final", "anneal", "weights"}:
            raise UsageError(f"--hyperparams: bad `kickstart` table {kickstart!r} (keys: coef, final, anneal, weights)")
        from .kickstart import KickstartPPO

        algo_cls = KickstartPPO
    import quadmanip

    def stage_env(stage: int) -> Any:
        """The bare env of curriculum ``stage`` (0: before the first ``at``)."""
        try:
            return make_env(args, task, mode, num_envs, stage_cfgs[stage], stagger)
        except quadmanip.QuadmanipError as e:
            where = f"--remote {args.remote}" if args.remote else "--set / hyperparams `env`"
            if stage > 0:
                where = f"--hyperparams: curriculum[{stage - 1}] (at {curriculum[stage - 1]['at']})"
            raise UsageError(f"{where}: {e}") from None

    def build(stage: int, norm_from: Path | bytes | None, norm_training: bool = True) -> Any:
        """The training env of ``stage`` under its wrappers; the normalisation statistics
        from a saved run (a path), a previous stage (its pickle) or new (None)."""
        venv = VecMonitor(stage_env(stage))
        if shaping:
            from .shaping import PrecisionBonus

            max_steps = int(venv.unwrapped._spec["max_steps"])
            try:
                venv = PrecisionBonus(venv, max_steps=max_steps, **shaping)
            except (TypeError, ValueError) as e:
                raise UsageError(f"--hyperparams: bad `shaping` table: {e}") from None
        if not normalize:
            if passthrough:
                raise UsageError("--hyperparams: normalize_passthrough needs normalize = true")
            return venv
        if isinstance(norm_from, Path):
            venv = VecNormalize.load(str(norm_from), venv)
        elif isinstance(norm_from, bytes):
            # VecNormalize pickles without its env (as `save` does): the statistics go on.
            norm = pickle.loads(norm_from)
            norm.set_venv(venv)
            venv = norm
        else:
            from .normalize import PassthroughVecNormalize, passthrough_index

            try:
                raw = passthrough_index(list(venv.unwrapped._spec["obs_names"]), passthrough)
            except ValueError as e:
                raise UsageError(f"--hyperparams: normalize_passthrough: {e}") from None
            # Without entries to pass through, SB3's own class (whose pickle any SB3 loads).
            venv = (PassthroughVecNormalize if raw else VecNormalize)(
                venv, norm_obs=True, norm_reward=norm_reward, clip_obs=10.0, gamma=hp.get("gamma", 0.99)
            )
            if raw:
                venv.passthrough = raw
        venv.training = norm_training
        return venv

    venv = build(0, resume_from[1] if resume_from is not None else None)
    # Every stage's env is built once now: a bad setting or an env whose observations or
    # actions differ from the first stage's is an error before training, not hours into it.
    for k in range(1, len(stage_cfgs)):
        probe = stage_env(k)
        same = (
            probe.observation_space == venv.observation_space
            and probe.action_space == venv.action_space
            and probe._spec["obs_names"] == venv.unwrapped._spec["obs_names"]
        )
        probe.close()
        if not same:
            raise UsageError(
                f"--hyperparams: curriculum[{k - 1}] (at {curriculum[k - 1]['at']}): the env's observations "
                "or actions differ from the first stage's (a stage may change the plant, the disturbances, "
                "the reward or the episodes, not what the policy sees or does)"
            )

    critic_index: list[int] = []
    if critic_only:
        if args.algo != "ppo":
            raise UsageError("--hyperparams: `critic_only` (an asymmetric actor-critic) is implemented for ppo only")
        from .normalize import passthrough_index

        try:
            critic_index = passthrough_index(list(venv.unwrapped._spec["obs_names"]), critic_only)
        except ValueError as e:
            raise UsageError(f"--hyperparams: critic_only: {e}") from None

    out.mkdir(parents=True, exist_ok=True)
    spec = venv.unwrapped._spec
    config = {
        "algo": args.algo,
        "task": task,
        "action_mode": mode,
        "num_envs": num_envs,
        "timesteps": timesteps,
        "seed": args.seed,
        "variant": args.variant,
        "normalize": normalize,
        "normalize_passthrough": passthrough,
        "critic_only": critic_only,
        "stagger": stagger,
        "torch_threads": args.torch_threads,
        "update_threads": update_threads,
        "remote": args.remote,
        # The policy's configuration: the last stage's (the first's is `curriculum[0]`).
        "env_config": stage_cfgs[-1],
        "curriculum": [
            {"at": 0 if k == 0 else curriculum[k - 1]["at"], "env_config": c} for k, c in enumerate(stage_cfgs)
        ]
        if curriculum
        else [],
        "hyperparams": hp,
        "shaping": shaping,
        "bc": bc,
        "kickstart": kickstart,
        "hyperparams_file": str(args.hyperparams),
        "time_budget_min": args.time_budget_min,
        "checkpoint_every": args.checkpoint_every,
        "env_spec": spec,
        "versions": versions(),
        "argv": sys.argv,
    }
    write_json(out / "config.json", config)

    if resume_from is not None:
        model = algo_cls.load(str(resume_from[0]), env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        print(f"resuming from {resume_from[0]} at {model.num_timesteps} steps")
    else:
        kwargs = {k: schedule(k, v) if k in SCHEDULED else v for k, v in hp.items()}
        if kickstart is not None:
            kwargs.update({f"kickstart_{k}": v for k, v in kickstart.items()})
        policy: Any = "MlpPolicy"
        if critic_index:
            from .asymmetric import AsymmetricActorCriticPolicy

            policy = AsymmetricActorCriticPolicy
            kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "critic_only": critic_index}
        try:
            model = algo_cls(
                policy, venv, seed=args.seed, device="cpu", tensorboard_log=str(out / "tb"), verbose=0, **kwargs
            )
        except ValueError as e:
            raise UsageError(f"--hyperparams: {e}") from None
    if kickstart is not None:
        from .kickstart import teacher_of

        model.set_teacher(teacher_of(venv))

    t0 = time.monotonic()
    start_steps = model.num_timesteps
    bc_summary = None
    if bc and resume_from is None:
        from .bc import warm_start

        if args.algo != "ppo":
            raise UsageError("--hyperparams: the `bc` warm start is implemented for ppo only")
        bc_args = dict(bc)
        critic_warmup = int(bc_args.pop("critic_warmup", 0))
        freeze_norm = bool(bc_args.pop("freeze_normalization", True))
        try:
            bc_summary = warm_start(model, venv, **bc_args)
        except TypeError as e:
            raise UsageError(f"--hyperparams: bad `bc` table: {e}") from None
        if normalize and freeze_norm:
            # The cloned weights act on observations normalised with these statistics; if
            # they kept drifting while PPO changes the state distribution, the inputs the
            # policy was fit on would shift under it.
            venv.training = False
        if critic_warmup > 0:
            from .bc import set_actor_frozen

            set_actor_frozen(model.policy, True)
            model.learn(total_timesteps=critic_warmup, reset_num_timesteps=False, tb_log_name=args.algo)
            set_actor_frozen(model.policy, False)
            bc_summary["critic_warmup_steps"] = critic_warmup

    class TimeBudget(BaseCallback):
        """Stops training when the wall-clock budget is used up."""

        def _on_step(self) -> bool:
            if args.time_budget_min is None:
                return True
            return (time.monotonic() - t0) < 60.0 * args.time_budget_min

    class UpdateThreads(BaseCallback):
        """The gradient updates on ``update_threads`` torch threads, everything else on
        ``--torch-threads``. PPO's update on 4096-sample minibatches is two thirds of a
        training run's time and gains from a second core; a 64-row policy call per step does
        not (baselines/experiments/2026-12-22/README.md, sessions 21 and 22)."""

        def _on_rollout_start(self) -> None:
            torch.set_num_threads(args.torch_threads)

        def _on_rollout_end(self) -> None:
            torch.set_num_threads(update_threads)

        def _on_training_end(self) -> None:
            torch.set_num_threads(args.torch_threads)

        def _on_step(self) -> bool:
            return True

    curve = None
    if args.eval_every > 0:
        from .curve import LearningCurve

        curve = LearningCurve(
            out,
            task,
            mode,
            stage_cfgs[-1],
            args.eval_every,
            args.eval_episodes,
            args.eval_seed,
            t0=t0,
            keep_best=args.keep_best,
        )
    callbacks = CallbackList(
        [
            # First: the learning curve's measurement at a rollout's start runs on
            # --torch-threads too.
            UpdateThreads(),
            CheckpointCallback(
                save_freq=max(1, args.checkpoint_every // num_envs),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=normalize,
            ),
            TimeBudget(),
            *([curve] if curve is not None else []),
        ]
    )

    def effective_config(env: Any) -> dict[str, Any] | None:
        native = getattr(env.unwrapped, "_native", None)  # None over --remote
        return json.loads(native.config_json()) if native is not None else None

    # The run's stages from the one its model is in: [at, end) env steps each.
    ends = [st["at"] for st in curriculum] + [timesteps]
    stage = sum(st["at"] <= model.num_timesteps for st in curriculum)
    stages_run: list[dict[str, Any]] = []
    for k in range(stage, len(ends)):
        if k > stage or (k > 0 and resume_from is not None):
            # The next stage's env (or a resumed run's, built as the first stage's to load
            # the model into): the statistics and the model go on, the episodes start anew.
            norm = pickle.dumps(venv) if normalize else None
            norm_training = bool(venv.training) if normalize else True
            venv.close()
            venv = build(k, norm, norm_training)
            model.set_env(venv)
            if kickstart is not None:
                model.set_teacher(teacher_of(venv))
        begin = model.num_timesteps
        began = time.monotonic()
        remaining = max(0, ends[k] - model.num_timesteps)
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                progress_bar=not args.no_progress,
                # A warm start counts its steps, so PPO continues from there; a later stage
                # continues the count (and a schedule runs on to the stage's end).
                reset_num_timesteps=resume_from is None and bc_summary is None and not stages_run,
                tb_log_name=f"{args.algo}",
            )
        stages_run.append(
            {
                "stage": k,
                "at": 0 if k == 0 else ends[k - 1],
                "from_steps": int(begin),
                "to_steps": int(model.num_timesteps),
                "wall_seconds": time.monotonic() - began,
                "env_config": effective_config(venv),
            }
        )
        if model.num_timesteps < ends[k]:  # stopped by the time budget
            break
    if curve is not None:
        if getattr(curve, "model", None) is None:
            # No PPO step ran (a warm start alone, `timesteps` below its steps): the curve's
            # one point is the warm-started policy.
            curve.init_callback(model)
        curve.final()
    wall = time.monotonic() - t0
    model.save(str(out / "model.zip"))
    if normalize:
        venv.save(str(out / "vecnormalize.pkl"))
    done = model.num_timesteps - start_steps
    summary = {
        "num_timesteps": int(model.num_timesteps),
        "steps_this_run": int(done),
        "wall_seconds": wall,
        "steps_per_second": done / wall if wall > 0 else None,
        "stopped_by_time_budget": bool(args.time_budget_min is not None and model.num_timesteps < timesteps),
        "behaviour_cloning": bc_summary,
        # What each curriculum stage ran on, as the env reported its configuration.
        "stages": stages_run if curriculum else [],
    }
    write_json(out / "train_summary.json", summary)
    if curve is not None and curve.best is not None:
        # The chosen policy took the whole run to choose.
        write_json(out / "best" / "train_summary.json", summary | {"selected": curve.best})
    venv.close()
    print(
        f"trained {args.algo} on {task} ({mode}) for {model.num_timesteps} steps "
        f"({done / max(wall, 1e-9):.0f} steps/s, {wall / 60:.1f} min); saved {out / 'model.zip'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
