"""The paper's experiments as named presets, and the per-domain protocol, in one place.

Pure Python (no JAX import), so that the command line can be checked before JAX
starts and before anything compiles.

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
from typing import Any

ENVS = ("racetrack", "bunny_world")
NUM_SETTINGS = 5  # paper Tables 1 and 2: five module-reward settings per domain
EPISODES_PER_EPOCH = 10  # paper appendix E: "the size of each training epoch being ten episodes"

# The agents the sweep runs, by CLI name -> the TrainConfig fields that make it. "gracias_lfs" is GRACIAS
# "learning from scratch" beside the pre-trained variants (paper 5.4, appendix D); gracias_td3 and
# gracias_sac are GRACIAS with another arbitrator (`gracias_jax.arbitrators`).
AGENTS: dict[str, dict[str, str]] = {
    "gracias": {"agent": "gracias"},
    "gracias_td3": {"agent": "gracias", "arbitrator": "td3"},
    "gracias_sac": {"agent": "gracias", "arbitrator": "sac"},
    "gmq": {"agent": "gmq"},
    "arbiq": {"agent": "arbiq"},
    "ddqn": {"agent": "ddqn"},
    "gracias_lfs": {"agent": "gracias"},
}
LABELS = {"gracias": "GRACIAS", "gracias_td3": "GRACIAS (TD3)", "gracias_sac": "GRACIAS (SAC)", "gmq": "GM-Q",
          "arbiq": "Arbi-Q", "ddqn": "DDQN", "gracias_lfs": "GRACIAS-LFS"}


def agent_config(name: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """TrainConfig fields of sweep agent `name` over `overrides` (--set): the agent's own fields win, and
    `arbitrator` (GRACIAS's) is left out for the agents that fix their own (GM-Q, Arbi-Q, DDQN)."""
    fields = {**overrides, **AGENTS[name]}
    if fields["agent"] != "gracias":
        fields.pop("arbitrator", None)
    return fields


MRL_AGENTS = ("gracias", "gracias_td3", "gracias_sac", "gmq", "arbiq")  # built from modules: pre-training applies


@dataclasses.dataclass(frozen=True)
class Protocol:
    """How the paper's episode counts map onto the step-based trainer, for one domain."""

    paper_episodes: int  # the paper's training budget (appendix E)
    train_steps_per_epoch: int  # ~ EPISODES_PER_EPOCH episodes of a typical length
    typical_episode_length: int  # the assumption behind train_steps_per_epoch
    test_episodes: int = 10
    max_steps_in_episode: int = 0  # the domain's cap (informational; the env params hold it)
    # TrainConfig fields this domain sets by default (measured, README); `--set KEY=VALUE` wins.
    config: dict[str, Any] = dataclasses.field(default_factory=dict)
    # What longer runs of this domain have shown (docs/results.md): summary.md quotes it under a
    # sweep that trained less than the paper's budget, so a small run says what it cannot show.
    budget_note: str = ""


PROTOCOL: dict[str, Protocol] = {
    # 200-step cap; a lap of the 50x50 ring takes ~60-100 steps once learnt, 200 before.
    "racetrack": Protocol(paper_episodes=2000, train_steps_per_epoch=1000, typical_episode_length=100,
                          max_steps_in_episode=200, budget_note=(
        "On Racetrack's full-budget grid (docs/results.md: 2000 episodes x 5 seeds, every setting) GM-Q's "
        "loss under incomparable scales shows from about 300 episodes (its mean test return over "
        "episodes 250-300: -65 in setting 1, -190 in settings 3 and 5), GRACIAS passes -100 only "
        "after 500-1200 episodes and overtakes GM-Q in settings 2-5 after about 1000, and Arbi-Q stays "
        "below GRACIAS throughout: GRACIAS's robustness needs 1000-2000 episodes to show.")),
    # 1000-step cap; a random policy is caught after ~140 steps, the heuristics live 380-870 (README).
    # The modules' rate, chosen by whether each module learns its own sub-task alone
    # (`python -m experiments.diagnostics.solo_modules`, docs/deviations.md): at the paper's 1e-2 most of
    # AvoidPredator's ReLUs die and it never learns to flee; at 3e-4 both modules meet issue 12's bar
    # on every seed (1e-3 misses it on one seed of three). --set module_lr=1e-2 gives the paper's back.
    "bunny_world": Protocol(paper_episodes=4000, train_steps_per_epoch=3000, typical_episode_length=300,
                            max_steps_in_episode=1000, config={"module_lr": 3e-4}),
}

COMPARABLE = {"racetrack": 1, "bunny_world": 1}  # paper 5.3 / appendix C: setting 1
INCOMPARABLE = {"racetrack": 5, "bunny_world": 2}  # paper 5.2: the settings where GM-Q fails
# The module that "pretrained-one" pre-trains by default (paper 5.4), as a module index.
PRETRAIN_MODULE = {"racetrack": 1, "bunny_world": 1}  # avoid_collision / avoid_predator


@dataclasses.dataclass(frozen=True)
class Preset:
    """One experiment of the paper: which agents, on which reward settings, with what pre-training."""

    name: str
    description: str
    agents: tuple[str, ...]
    settings: dict[str, tuple[int, ...]]  # per env, 1-based as the paper numbers them
    seeds: int = 5
    episodes: dict[str, int] | None = None  # per env; None = the paper's budget
    pretrain: str = "none"  # none | one (one module pre-trained, frozen) | all (every module)

    def budget(self, env: str) -> int:
        return (self.episodes or {}).get(env, PROTOCOL[env].paper_episodes)


_ALL = tuple(range(1, NUM_SETTINGS + 1))
# The pre-trained experiments run on the incomparable settings: paper 5.4 has GM-Q "suffer from the
# reward scale incomparability" there.
_BASELINES = ("gracias", "gmq", "arbiq", "ddqn")
_PRETRAINED = ("gracias", "gmq", "arbiq", "ddqn", "gracias_lfs")

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("default", "A small grid (every agent on every reward setting, 3 seeds, 400 episodes on Racetrack): "
               "about five minutes on 2 cores, long enough for GM-Q's loss under incomparable scales to show.",
               _BASELINES, {e: _ALL for e in ENVS}, seeds=3, episodes={"racetrack": 400, "bunny_world": 100}),
        Preset("incomparable", "Paper 5.2, figure 3 (appendix F: figure 5): incomparable module reward scales.",
               _BASELINES, {e: (INCOMPARABLE[e],) for e in ENVS}),
        Preset("comparable", "Paper 5.3, figure 4 (appendix F: figure 6): comparable module reward scales (setting 1).",
               _BASELINES, {e: (COMPARABLE[e],) for e in ENVS}),
        Preset("pretrained-one", "Paper 5.4, figure 5 (appendix F: figure 7): one module pre-trained and frozen; "
               "DDQN and GRACIAS-LFS learn from scratch.",
               _PRETRAINED, {e: (INCOMPARABLE[e],) for e in ENVS}, pretrain="one"),
        Preset("pretrained-all", "Paper appendix D, figure 4: every module pre-trained and frozen, only the arbitrator "
               "learns; DDQN and GRACIAS-LFS learn from scratch.",
               _PRETRAINED, {e: (INCOMPARABLE[e],) for e in ENVS}, pretrain="all"),
        Preset("sensitivity", "Paper 5.5, figure 6 and appendix C: all five reward settings for every MRL agent.",
               MRL_AGENTS, {e: _ALL for e in ENVS}),
    )
}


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
    p = PROTOCOL[env]
    return dict(
        episodes=episodes,
        episodes_per_epoch=EPISODES_PER_EPOCH,
        num_epochs=num_epochs(episodes),
        train_steps_per_epoch=train_steps_per_epoch,
        typical_episode_length=p.typical_episode_length,
        test_episodes=test_episodes,
        paper_episodes=p.paper_episodes,
        note=("Epochs are step-based: each is train_steps_per_epoch env steps (about "
              f"{EPISODES_PER_EPOCH} episodes of the typical length) then test_episodes greedy test "
              "episodes; metrics.csv records the training episodes actually finished."),
    )
