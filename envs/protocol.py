"""How the sweep runs a domain: the `Protocol` a domain module exports as `PROTOCOL` beside its `REWARD_SETTINGS`.

    PROTOCOL = Protocol(episodes=2000, typical_episode_length=100, incomparable=5, from_paper=True)

Every field has a default, so a new domain needs none of them (a module without `PROTOCOL` gets
`Protocol()`). Pure Python, no JAX: `experiments.presets` reads it, and a domain module imports it.

The sweep counts training episodes in epochs of `EPISODES_PER_EPOCH` episodes; its epochs are
step-based, so an epoch is `train_steps_per_epoch` env steps, by default `EPISODES_PER_EPOCH`
episodes of `typical_episode_length` steps.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

EPISODES_PER_EPOCH = 10  # paper appendix E: "the size of each training epoch being ten episodes"


def _positive_multiple(episodes: int) -> int:
    return max(EPISODES_PER_EPOCH, episodes // EPISODES_PER_EPOCH * EPISODES_PER_EPOCH)


@dataclasses.dataclass(frozen=True)
class Protocol:
    """A domain's sweep protocol; each field's default is what a domain that says nothing gets."""

    # Training episodes per run of the paper's presets (incomparable, comparable, pretrained-*, sensitivity);
    # `from_paper` says it is the paper's budget (appendix E), so summary.md calls it "the paper's".
    episodes: int = 1000
    from_paper: bool = False
    # The small `default` preset's budget; None: a tenth of `episodes` (at least one epoch).
    default_preset_episodes: int | None = None
    typical_episode_length: int = 100  # the assumption behind train_steps_per_epoch
    train_steps_per_epoch: int | None = None  # None: EPISODES_PER_EPOCH * typical_episode_length
    test_episodes: int = 10  # greedy test episodes per epoch
    comparable: int = 1  # the reward setting (1-based) whose module scales are comparable (paper 5.3)
    incomparable: int | None = None  # the setting where GM-Q should suffer (paper 5.2); None: the last setting
    pretrain_module: int = 0  # the module (0-based index) that the pretrained-one preset pre-trains (paper 5.4)
    # TrainConfig fields this domain sets by default (measured values, or its literature's: the MO domains'
    # discount); the sweep's `--set KEY=VALUE` wins.
    config: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    # Exploration scaled to the run's budget: epsilon falls to its end value over this fraction of the run's
    # training env steps (`epsilon_decay_steps`, set by the sweep's plan from the run's epochs; `--set
    # epsilon_decay_steps=N` wins; the pre-training runs get the same fraction of their own budget). None: the
    # config's fixed `epsilon_decay_steps` (TrainConfig's default or `config`'s).
    exploration_fraction: float | None = None
    # What longer runs of this domain have shown: summary.md quotes it under a sweep that trained less
    # than `episodes`, so a small run says what it cannot show.
    budget_note: str = ""
    # The paper's claims about this domain alone that summary.md checks besides the general ones
    # (experiments.report.claims: "gmq_qbert", GM-Q does not learn a good policy on Qbert, paper 5.3).
    paper_claims: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("episodes", "typical_episode_length", "test_episodes", "comparable"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"Protocol.{name} must be an integer >= 1, got {value!r}.")
        for name in ("default_preset_episodes", "train_steps_per_epoch", "incomparable"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"Protocol.{name} must be None or an integer >= 1, got {value!r}.")
        if (
            isinstance(self.pretrain_module, bool)
            or not isinstance(self.pretrain_module, int)
            or self.pretrain_module < 0
        ):
            raise ValueError(f"Protocol.pretrain_module must be a module index >= 0, got {self.pretrain_module!r}.")
        f = self.exploration_fraction
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float)) or not 0 < f <= 1):
            raise ValueError(f"Protocol.exploration_fraction must be None or a number in (0, 1], got {f!r}.")
        for name in ("episodes", "default_preset_episodes"):
            value = getattr(self, name)
            if value is not None and value % EPISODES_PER_EPOCH:
                raise ValueError(
                    f"Protocol.{name} must be a multiple of {EPISODES_PER_EPOCH} (one epoch), got {value}."
                )

    @property
    def steps_per_epoch(self) -> int:
        return self.train_steps_per_epoch or EPISODES_PER_EPOCH * self.typical_episode_length

    @property
    def quick_episodes(self) -> int:
        """The `default` preset's budget."""
        return self.default_preset_episodes or _positive_multiple(self.episodes // 10)

    def epsilon_decay_steps(self, train_env_steps: int) -> int | None:
        """The run's `epsilon_decay_steps` by `exploration_fraction` (at least 1 step), None where it is not set."""
        if self.exploration_fraction is None:
            return None
        return max(1, round(self.exploration_fraction * train_env_steps))

    def incomparable_setting(self, num_settings: int) -> int:
        return self.incomparable or num_settings

    def checked(self, domain: str, num_settings: int, num_modules: int | None = None) -> Protocol:
        """Itself, if its settings and module lie within the domain's; else a one-line ValueError."""
        for name, k in (("comparable", self.comparable), ("incomparable", self.incomparable_setting(num_settings))):
            if not 1 <= k <= num_settings:
                raise ValueError(
                    f"{domain}: PROTOCOL.{name} is setting {k}, but the domain has reward settings "
                    f"1..{num_settings}; change PROTOCOL or REWARD_SETTINGS."
                )
        if num_modules is not None and self.pretrain_module >= num_modules:
            raise ValueError(
                f"{domain}: PROTOCOL.pretrain_module is {self.pretrain_module}, but the domain has "
                f"modules 0..{num_modules - 1}; change PROTOCOL.pretrain_module."
            )
        return self
