"""The command line of a domain whose games live outside JAX (ALE's, a plain-Python simulator's such as
MO-Gymnasium's, `envs.host_env`): its own flags, its games and its trainer's options. Every other part of
its sweep (grid runner, metric rows, checkpoints, NaN/Inf guard, summary) is the vector domains'; only the
grid's runs go one after another (`gracias_jax.grids.one_by_one`), and a resumed run gets new games (its
`TrainerFamily.restart`) unless the simulator saves them with each checkpoint (`snapshot` / `restore`).

The domain's trainer family (`gracias_jax.families`, named by its env class's `trainer_family`) says
which: a family whose runs are vmapped (every pure-JAX domain) adds nothing here (`of` is None); any other
gets `HOST_GAMES`, or its own entry in `FLAGS` (ALE's). The flags are added to the sweep's parser once
the domain is known (`add_flags`), checked (`resolve`: one line, exit 2) and recorded in the sweep's spec
(`SweepSpec.domain_set`), so that `--resume` and the "another sweep in this folder" refusal work as for
every domain.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from experiments import cli
from experiments.presets import EPISODES_PER_EPOCH

if TYPE_CHECKING:
    from gracias_jax.loop import TrainerFamily


@dataclasses.dataclass(frozen=True)
class HostDomain:
    # (parser) -> None: the domain's own flags; each one recorded (its dest, in `recorded`) or a shortcut.
    add_flags: Callable[[argparse.ArgumentParser], None]
    recorded: tuple[str, ...]  # the dests of the flags that go into SweepSpec.domain_set
    # (args, protocol) -> a one-line problem or None; may fill args.episodes / args.steps_per_epoch.
    resolve: Callable[[argparse.Namespace, Any], str | None]
    # (env name, domain_set, env_overrides, test_episodes) -> (train env, test env)
    make_envs: Callable[[str, dict[str, Any], dict[str, Any], int], tuple[Any, Any]]
    # (domain_set) -> the domain's options of `gracias_jax.make_trainer`
    trainer_options: Callable[[dict[str, Any]], dict[str, Any]]


class SetShortcut(argparse.Action):
    """`--buffer-size N` as `--set buffer_size=N`: recorded with --set (experiments.sweep.flags adds it there)."""

    def __init__(self, option_strings: list[str], dest: str, key: str, **kwargs: Any) -> None:
        super().__init__(option_strings, "set_shortcuts", **kwargs)
        self.key = key

    def __call__(self, parser: Any, namespace: Any, value: Any, option_string: Any = None) -> None:
        namespace.set_shortcuts = [*(getattr(namespace, "set_shortcuts", None) or []), (self.key, str(value))]


def _num_envs_flag(group: Any, default: int, what: str) -> None:
    group.add_argument(
        "--num-envs",
        type=cli.positive("--num-envs"),
        default=default,
        help=f"{what} per run, stepped together by one host call; one update of every learner per "
        f"vector step (default {default})",
    )


def _epoch_steps(args: argparse.Namespace, default: int) -> str | None:
    """--steps-per-epoch (default `default` rounded up to whole vector steps), checked against --num-envs."""
    e = args.num_envs
    if args.steps_per_epoch is None:
        args.steps_per_epoch = -(-default // e) * e
    if args.steps_per_epoch % e:
        return f"--steps-per-epoch {args.steps_per_epoch} must be a multiple of --num-envs {e} (one vector step)"
    return None


# ------------------------------------------------------------------------------------------------ Qbert


def _qbert_flags(parser: argparse.ArgumentParser) -> None:
    from envs.qbert import QBERT_NUM_ENVS
    from gracias_jax.families.ale import MAX_TEST_STEPS

    g = parser.add_argument_group("Qbert (--env qbert; docs/qbert.md)")
    _steps_flag(g, "the paper's 30,000,000 for the paper's presets")
    g.add_argument(
        "--epoch-steps",
        dest="steps_per_epoch",
        type=cli.positive("--epoch-steps"),
        metavar="N",
        help="the same as --steps-per-epoch (default the paper's 40,000)",
    )
    _num_envs_flag(g, QBERT_NUM_ENVS, "ALE games")
    g.add_argument(
        "--max-test-steps",
        type=cli.positive("--max-test-steps"),
        default=MAX_TEST_STEPS,
        help=f"bound on a test epoch's steps (default {MAX_TEST_STEPS}, ALE's episode cap)",
    )
    g.add_argument(
        "--sticky-actions",
        type=cli.number("--sticky-actions", lo=0, hi=1),
        default=0.0,
        help="ALE repeat_action_probability (default 0)",
    )
    g.add_argument(
        "--global-reward-scale",
        type=cli.number("--global-reward-scale", lo=0, lo_open=True),
        default=1.0,
        help="multiplies the game score the arbitrator / DDQN learn from (default 1)",
    )
    g.add_argument(
        "--num-threads",
        type=cli.positive("--num-threads", allow_zero=True),
        default=0,
        help="ALE worker threads (0: ALE's default)",
    )
    for flag, key in (
        ("--buffer-size", "buffer_size"),
        ("--batch-size", "batch_size"),
        ("--learning-starts", "learning_starts"),
    ):
        g.add_argument(
            flag,
            action=SetShortcut,
            key=key,
            metavar="N",
            type=cli.positive(flag, allow_zero=key == "learning_starts"),
            help=f"the same as --set {key}=N",
        )


def _steps_flag(group: Any, paper: str) -> None:
    group.add_argument(
        "--steps",
        type=cli.positive("--steps"),
        help="env steps per run, all its games together, instead of --episodes: steps / "
        f"steps-per-epoch epochs (default: the preset's budget; {paper})",
    )


def _run_steps(args: argparse.Namespace) -> str | None:
    """--steps as whole epochs of --steps-per-epoch (recorded as their episodes, 10 per epoch)."""
    if args.steps is None:
        return None
    if args.episodes is not None:
        return "--steps and --episodes both set the run's length; give one"
    if args.steps < args.steps_per_epoch:
        return f"--steps {args.steps} is less than one epoch (--steps-per-epoch {args.steps_per_epoch})"
    epochs = args.steps // args.steps_per_epoch
    if epochs * args.steps_per_epoch != args.steps:
        print(
            f"note: --steps {args.steps} is not a multiple of --steps-per-epoch {args.steps_per_epoch}; running "
            f"{epochs} epochs = {epochs * args.steps_per_epoch} steps",
            file=sys.stderr,
        )
    args.episodes = epochs * EPISODES_PER_EPOCH
    return None


def _qbert_resolve(args: argparse.Namespace, protocol: Any) -> str | None:
    return _epoch_steps(args, protocol.steps_per_epoch) or _run_steps(args)


def _qbert_envs(name: str, flags: dict[str, Any], overrides: dict[str, Any], test_episodes: int) -> tuple[Any, Any]:
    import envs

    games = dict(sticky_actions=flags["sticky_actions"], num_threads=flags["num_threads"])
    return (
        envs.make(name, num_envs=flags["num_envs"], **games, **overrides)[0],
        envs.make(name, num_envs=test_episodes, **games, **overrides)[0],
    )


def _qbert_trainer_options(flags: dict[str, Any]) -> dict[str, Any]:
    return dict(max_test_steps=flags["max_test_steps"], global_reward_scale=flags["global_reward_scale"])


# ------------------------------------------------------------------------------------------------ MO-Gymnasium


def _mo_flags(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group(
        "host games (--env mo:<id>, --env qbert_ram, a plain-Python simulator: envs.host_env)"
    )
    _num_envs_flag(g, 4, "games")
    _steps_flag(g, "the domain's PROTOCOL")


def _mo_resolve(args: argparse.Namespace, protocol: Any) -> str | None:
    if "num_envs" in dict(args.env_set):
        return "--env-set num_envs: use --num-envs"
    cap = dict(args.env_set).get("max_episode_steps")  # the epochs hold 10 episodes of the episode cap
    default = protocol.steps_per_epoch if cap is None or not cap.isdigit() else EPISODES_PER_EPOCH * int(cap)
    return _epoch_steps(args, default) or _run_steps(args)


def _mo_envs(name: str, flags: dict[str, Any], overrides: dict[str, Any], test_episodes: int) -> tuple[Any, Any]:
    import envs

    return (
        envs.make(name, num_envs=flags["num_envs"], **overrides)[0],
        envs.make(name, num_envs=test_episodes, **overrides)[0],
    )


def _mo_trainer_options(flags: dict[str, Any]) -> dict[str, Any]:
    return {}  # the host games' trainer has no options of its own


HOST_GAMES = HostDomain(_mo_flags, ("num_envs",), _mo_resolve, _mo_envs, _mo_trainer_options)

# A family's own command line, where it has more than HOST_GAMES (by `TrainerFamily.name`).
FLAGS: dict[str, HostDomain] = {
    "ale": HostDomain(
        _qbert_flags,
        ("num_envs", "max_test_steps", "sticky_actions", "global_reward_scale", "num_threads"),
        _qbert_resolve,
        _qbert_envs,
        _qbert_trainer_options,
    ),
}


def family(env: str) -> TrainerFamily:
    """The trainer family of domain `env` (ValueError, naming the known ones, for an unknown one). Imports the
    domain."""
    import envs
    from gracias_jax import families

    return families.of(envs.domain(env).ENV_CLASS)


def of(env: str) -> HostDomain | None:
    """The command line of domain `env`: None when its family's runs are vmapped. Imports the domain."""
    return command_line(family(env))


def command_line(f: TrainerFamily) -> HostDomain | None:
    """The command line of family `f`'s domains: None when its runs are vmapped."""
    return None if f.vmapped else FLAGS.get(f.name, HOST_GAMES)
