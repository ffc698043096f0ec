"""The paper's experiments as named presets, and how they read each domain's protocol.

Pure Python (no JAX import), so that the command line can be checked before JAX
starts and before anything compiles. What a preset means on a domain (its reward
settings, its budget) comes from the domain's own `PROTOCOL` (`envs/protocol.py`),
read by `protocol(env)` once JAX may start.

Protocol. The paper counts training episodes (epochs of 10 training episodes,
each followed by 10 greedy test episodes; Racetrack 2000 episodes, Bunny World
4000). The trainer's epochs are step-based (`train_steps_per_epoch` env steps,
then `test_episodes` greedy episodes), so `--episodes E` becomes
`num_epochs = E / 10` epochs of `train_steps_per_epoch` steps, chosen per domain
as 10 episodes of a typical length. The episodes actually finished are recorded
per epoch (`train_episodes` in metrics.csv).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from gracias_jax.agents import AGENTS, label_of

EPISODES_PER_EPOCH = 10  # paper appendix E: "the size of each training epoch being ten episodes"


def agent_config(name: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """TrainConfig fields of sweep agent `name` (`gracias_jax.agents`) over `overrides` (--set): the agent's
    own fields win, and `arbitrator` (GRACIAS's) is left out for the agents that fix their own."""
    fields = {**overrides, **AGENTS[name].config_fields}
    if AGENTS[fields["agent"]].arbitrator is not None:
        fields.pop("arbitrator", None)
    return fields


def protocol(env: str) -> Any:
    """The domain's `envs.protocol.Protocol` (its `PROTOCOL`, or the defaults), read from the domain module.

    Imports the domain, which starts JAX: call it after the device count is set (`experiments.sweep.run`).
    """
    import envs

    return envs.protocol(env)


def num_settings(env: str, preset: str | None = None) -> int:
    """How many reward settings the domain declares (`REWARD_SETTINGS`), or, for `--preset front`, how many
    preference vectors it has (`experiments.front`); imports it like `protocol`."""
    import envs

    if preset is not None and PRESETS[preset].settings == "front":
        from experiments import front

        return len(front.preferences(front.num_objectives(env)))
    return len(envs.domain(env).REWARD_SETTINGS)


def setting_params(preset: str, env: str, k: int, overrides: dict[str, Any]) -> Any:
    """Setting k's env params under `preset`: the domain's reward setting k, or preference k (`--preset front`)."""
    import envs

    if PRESETS[preset].settings == "front":
        from experiments import front

        return front.setting_params(env, k, overrides)
    if PRESETS[preset].settings == "conditioned":
        from experiments import conditioned

        return conditioned.setting_params(env, k, overrides)
    return envs.reward_settings(env, k, **overrides)


@dataclasses.dataclass(frozen=True)
class Preset:
    """One experiment of the paper: which agents, on which reward settings, with what pre-training."""

    name: str
    description: str
    agents: tuple[str, ...]
    # "all" | "comparable" | "incomparable" (the domain's protocol) | "front" (preference vectors) | "conditioned"
    # (setting 1 alone, its agents conditioned on a preference drawn per episode: experiments/conditioned.py)
    settings: str
    seeds: int = 5
    quick: bool = False  # the domain's small budget (Protocol.quick_episodes) instead of its full one
    pretrain: str = "none"  # none | one (one module pre-trained, frozen) | all (every module)
    # summary.md's first words for this preset, true on any domain and budget (`run_description` adds the run's
    # own agents, domain, settings, seeds and budget); `description` (--help) may speak of the default domain.
    lead: str = ""
    # TrainConfig fields this preset sets for one agent (by sweep name), over the domain's; `--set` wins.
    agent_config: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)

    def budget(self, env: str) -> int:
        """Its default `--episodes` on `env`."""
        p = protocol(env)
        return self.scaled(env, p.quick_episodes if self.quick else p.episodes)

    def full_budget(self, env: str) -> int:
        """The domain's full budget as this preset spends it (summary.md's "## Budget" compares a run with it)."""
        return self.scaled(env, protocol(env).episodes)

    def scaled(self, env: str, episodes: int) -> int:
        if self.settings == "conditioned":  # what the front preset spends on all its preferences together
            from experiments import conditioned

            return conditioned.budget_episodes(env, episodes)
        return episodes

    def settings_of(self, env: str) -> tuple[int, ...]:
        """This preset's reward settings on `env`, 1-based."""
        n = num_settings(env, self.name)
        if self.settings in ("all", "front"):
            return tuple(range(1, n + 1))
        if self.settings == "conditioned":
            return (1,)
        p = protocol(env)
        return (p.comparable,) if self.settings == "comparable" else (p.incomparable_setting(n),)


# The pre-trained experiments run on the incomparable settings: paper 5.4 has GM-Q "suffer from the
# reward scale incomparability" there.
_BASELINES = ("gracias", "gmq", "arbiq", "ddqn")
_PAPER_MRL = ("gracias", "gmq", "arbiq")  # the paper's modular agents; TD3 / SAC arbitrators by --agents
_PRETRAINED = ("gracias", "gmq", "arbiq", "ddqn", "gracias_lfs")
# On a preference front GM-Q weighs its modules (one per objective) by the preference, not by 1: the zero-cost
# baseline of a modular agent (gracias_jax/arbitrators/equal.py).
_PREFERENCE_GMQ = {"gmq": {"equal.weights": "preference"}}

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "default",
            "A small grid (every agent on every reward setting, 3 seeds, 400 episodes on Racetrack): "
            "minutes on a two-core CPU (docs/results/default-racetrack-400x3's summary.md times one run), long "
            "enough for GM-Q's loss under incomparable scales to show.",
            _BASELINES,
            "all",
            seeds=3,
            quick=True,
            lead="A small grid (the default preset)",
        ),
        Preset(
            "incomparable",
            "Paper 5.2, figure 3 (appendix F: figure 5): incomparable module reward scales.",
            _BASELINES,
            "incomparable",
            lead="The experiment of paper 5.2 (figure 3): incomparable module reward scales",
        ),
        Preset(
            "comparable",
            "Paper 5.3, figure 4 (appendix F: figure 6): comparable module reward scales (setting 1).",
            _BASELINES,
            "comparable",
            lead="The experiment of paper 5.3 (figure 4): comparable module reward scales",
        ),
        Preset(
            "pretrained-one",
            "Paper 5.4, figure 5 (appendix F: figure 7): one module pre-trained and frozen; "
            "DDQN and GRACIAS-LFS learn from scratch.",
            _PRETRAINED,
            "incomparable",
            pretrain="one",
            lead="The experiment of paper 5.4 (figure 5): one module pre-trained and frozen, DDQN and GRACIAS-LFS "
            "from scratch",
        ),
        Preset(
            "pretrained-all",
            "Paper appendix D, figure 4: every module pre-trained and frozen, only the arbitrator "
            "learns; DDQN and GRACIAS-LFS learn from scratch.",
            _PRETRAINED,
            "incomparable",
            pretrain="all",
            lead="The experiment of paper appendix D: every module pre-trained and frozen, only the arbitrator "
            "learns; DDQN and GRACIAS-LFS from scratch",
        ),
        Preset(
            "sensitivity",
            "Paper 5.5, figure 6 and appendix C: every reward setting of the domain (the paper's "
            "five) for the paper's three MRL agents (add GRACIAS's other arbitrators with --agents).",
            _PAPER_MRL,
            "all",
            lead="The experiment of paper 5.5 (figure 6, appendix C): the agents across the domain's reward settings",
        ),
        Preset(
            "front",
            "A preference front (MO domains: mo:<id>, deep_sea_treasure): each setting is a preference "
            "vector, the global reward's weights (11 evenly spaced for two objectives), every module at its own "
            "scale (GM-Q weighs its modules by the preference, not by 1); per agent the final policies' mean "
            "vector returns, undiscounted and at the training discount, their hypervolume, expected utility and "
            "maximum utility loss, and the true front where known (experiments/front.py).",
            _BASELINES,
            "front",
            seeds=3,
            lead="A preference front (the front preset): each setting is a "
            "preference vector, the global reward's weights",
            agent_config=_PREFERENCE_GMQ,
        ),
        Preset(
            "front-pretrained",
            "The front preset with every module pre-trained alone and frozen first: the "
            "modules' rewards do not depend on the preference, so only the arbitrator learns it (experiments/"
            "front.py); compare with --preset front at the same budget.",
            _PAPER_MRL,
            "front",
            seeds=3,
            pretrain="all",
            lead="A preference front with every module pre-trained alone and frozen (the front-pretrained "
            "preset): each setting is a preference vector, the global reward's weights; only the "
            "arbitrator learns it",
            agent_config=_PREFERENCE_GMQ,
        ),
        Preset(
            "conditioned",
            "One training for every preference (MO domains): the preference-conditioned agents (GRACIAS-PC, "
            "Arbi-Q-PC, DDQN-PC: omega drawn per episode, seen by the arbitrator and DDQN, never a module) train "
            "once per seed for the env steps of the whole front preset, then play every preference of its grid; "
            "the front's measures as --preset front's, beside GRACIAS-PC's modules weighed by w = omega "
            "(experiments/conditioned.py).",
            ("gracias_pc", "arbiq_pc", "ddqn_pc"),
            "conditioned",
            seeds=3,
            lead="One training for every preference (the conditioned preset): each agent conditioned on a "
            "preference drawn per training episode, then played at every preference of the front preset's grid",
        ),
    )
}


def plural(n: int, word: str) -> str:
    """'1 seed', '3 seeds'."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def seeds_words(seeds: int | Mapping[str, int]) -> str:
    """'3 seeds'; per agent (a merged folder's, `experiments.sweep.merge`) 'GRACIAS 2 seeds, DDQN 1 seed' where
    the counts differ."""
    if not isinstance(seeds, Mapping):
        return plural(seeds, "seed")
    if len(set(seeds.values())) == 1:
        return plural(next(iter(seeds.values())), "seed")
    return ", ".join(f"{label_of(a)} {plural(n, 'seed')}" for a, n in seeds.items())


def run_description(
    preset: str,
    env: str,
    agents: Sequence[str],
    settings: Sequence[int],
    seeds: int | Mapping[str, int],
    num_epochs: int,
    steps_per_epoch: int,
) -> str:
    """summary.md's first paragraph: the preset's lead and this run's own grid, so that every word is true of
    the run (a user's domain, another budget or seed count), unlike the --help text written for the default."""
    who = ", ".join(label_of(a) for a in agents)
    where = f"setting{'s' if len(settings) > 1 else ''} {', '.join(map(str, settings))}"
    return (
        f"{PRESETS[preset].lead}. This run: {who} on {where} of {env}, {seeds_words(seeds)}, "
        f"{plural(num_epochs, 'epoch')} of {steps_per_epoch:,} training env steps per run."
    )


def num_epochs(episodes: int) -> int:
    """Training epochs for a budget of `episodes` training episodes (10 per epoch)."""
    if episodes < EPISODES_PER_EPOCH or episodes % EPISODES_PER_EPOCH:
        raise ValueError(
            f"--episodes must be a positive multiple of {EPISODES_PER_EPOCH} (one epoch = "
            f"{EPISODES_PER_EPOCH} training episodes), got {episodes}."
        )
    return episodes // EPISODES_PER_EPOCH


def protocol_record(env: str, episodes: int, train_steps_per_epoch: int, test_episodes: int) -> dict[str, Any]:
    """The episodes -> steps mapping as written into config.json."""
    p = protocol(env)
    return dict(
        episodes=episodes,
        episodes_per_epoch=EPISODES_PER_EPOCH,
        num_epochs=num_epochs(episodes),
        train_steps_per_epoch=train_steps_per_epoch,
        typical_episode_length=p.typical_episode_length,
        test_episodes=test_episodes,
        budget_episodes=p.episodes,
        budget_from_paper=p.from_paper,
        domain_config=dict(p.config),  # the domain's TrainConfig defaults (PROTOCOL.config; --set wins)
        exploration_fraction=p.exploration_fraction,  # epsilon_decay_steps = this x the run's env steps (None: fixed)
        note=(
            "Epochs are step-based: each is train_steps_per_epoch env steps (about "
            f"{EPISODES_PER_EPOCH} episodes of the typical length) then test_episodes greedy test "
            "episodes; metrics.csv records the training episodes actually finished."
        ),
    )
