"""Training configuration: one frozen dataclass, validated before anything compiles.

Defaults are the paper's Tables 5 (module Double-DQN) and 6 (arbitrator DDPG).
Its learning rates (modules 1e-2 > arbitrator 1e-3: the two-timescale condition
of section 4.4) were measured to learn here, and faster than the authors' code's
lower rates; `LOW_LR_PRESET` holds those for comparison (docs/deviations.md, "Learning rates").

Each arbitrator's own settings come with its plug-in (`gracias_jax.arbitrators.register(name, builder,
fields)`): `TrainConfig.arbitrators` holds them, `make_config` and `--set` take them as `<arbitrator>.<field>`.
The built-ins' settings were once fields of `TrainConfig` itself; their flat names (`FLAT_NAMES`) are still
taken, so config.json records and `--set` lines of that time load unchanged (`make_config` migrates them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from gracias_jax import arbitrators
from gracias_jax.agents import AGENTS, LIBRARY_AGENTS
from gracias_jax.fields import (
    BOOLS,
    INTS,
    Check,
    FieldError,
    bounded,
    check_value,
    checked_values,
    checks,
    from_text,
    validate,
)

LR_SCHEDULES = ("constant", "two_timescale")
REPLAYS = ("uniform", "prioritized")  # `TrainConfig.replay`

# The built-in arbitrators' settings under the names they had as TrainConfig's own fields (config.json's
# "agents" and "spec.set" before issue 37, the docs' `--set` lines): each still names its setting.
FLAT_NAMES: dict[str, str] = {
    "actor_preactivation_l2": "ddpg.preactivation_l2",
    "td3_target_noise": "td3.target_noise",
    "td3_noise_clip": "td3.noise_clip",
    "td3_policy_delay": "td3.policy_delay",
    "sac_initial_alpha": "sac.initial_alpha",
    "sac_target_entropy": "sac.target_entropy",
    "gmq_weights": "equal.weights",
}


@dataclasses.dataclass(frozen=True)
class _Shared:
    """`TrainConfig`'s first fields: the agent, the protocol, replay, exploration, the modules and what
    the arbitrators share."""

    agent: str = bounded("gracias", kind=str, choices=LIBRARY_AGENTS)  # `gracias_jax.agents`
    # GRACIAS's arbitrator, by name (`gracias_jax.arbitrators`): ddpg (the paper's), td3, sac, or one
    # registered with `gracias_jax.arbitrators.register`. The other agents fix their own.
    arbitrator: str = bounded("ddpg", kind=str)
    # For agent="solo": which module learns alone, acting on its own greedy policy.
    solo_module: int = bounded(0, kind=int, lo=0)

    # Protocol.
    num_epochs: int = bounded(20, kind=int, lo=1)
    train_steps_per_epoch: int = bounded(1000, kind=int, lo=1)
    test_episodes: int = bounded(10, kind=int, lo=1)
    learning_starts: int = bounded(500, kind=int, lo=0)  # env steps of experience before the first update

    # Replay (one store per run; every learner samples its own minibatches from it).
    buffer_size: int = bounded(50_000, kind=int, lo=1, paper=50_000)
    batch_size: int = bounded(32, kind=int, lo=1, paper=32)
    # How the learners sample it: "uniform" (the paper's) or "prioritized", proportional prioritised replay
    # (Schaul et al. 2016; not in the paper: docs/deviations.md), every learner with its own priorities
    # (`gracias_jax.replay.prioritized`). P(i) = p_i^alpha / sum_k p_k^alpha, p_i = |td_i| + priority_epsilon,
    # new transitions at the largest priority so far, importance weights (N P(i))^-beta / max with beta
    # going linearly from priority_beta_start to 1 over the run.
    replay: str = bounded("uniform", kind=str, choices=REPLAYS)
    priority_alpha: float = bounded(0.6, lo=0)
    priority_beta_start: float = bounded(0.4, lo=0, hi=1)
    priority_epsilon: float = bounded(1e-6, lo=0, lo_open=True)
    # A preference-conditioned agent (`gracias_jax.preference`): each transition the arbitrator (and DDQN-PC's net)
    # samples is also learnt under this many other preferences, drawn from Dirichlet(1) (Envelope-style
    # relabelling; 3: four preferences per transition, as Envelope Q-learning's num_sample_w = 4). 0: none.
    preference_relabel: int = bounded(3, kind=int, lo=0)

    # Exploration: epsilon-greedy (GM-Q, Arbi-Q, DDQN) / probability of noise on w (GRACIAS).
    epsilon_start: float = bounded(1.0, lo=0, hi=1)
    epsilon_end: float = bounded(0.05, lo=0, hi=1)
    epsilon_decay_steps: int = bounded(10_000, kind=int, lo=1)
    # Half-width of the uniform noise added to w w.p. epsilon, then clipped to [0, 1] (weights live in [0, 1]).
    weight_noise: float = bounded(1.0, lo=0, hi=1)

    # Modules: Double-DQN, paper Table 5.
    module_lr: float = bounded(1e-2, lo=0, lo_open=True, paper=1e-2)
    module_gamma: float = bounded(0.9, lo=0, hi=1, hi_open=True, paper=0.9)
    module_hidden: tuple[int, ...] = bounded((64, 64, 32), kind=INTS, lo=1)
    # Hard copy of the online network every this many updates.
    target_update_period: int = bounded(200, kind=int, lo=1, paper=200)

    # Arbitrator: DDPG (GRACIAS) or a DQN over module indices (Arbi-Q), paper Table 6.
    # DDPG: the critic's (and the actor's, unless actor_lr is set).
    arbitrator_lr: float = bounded(1e-3, lo=0, lo_open=True, paper=1e-3)
    # DDPG actor's own rate (Lillicrap et al.: 10x below the critic's).
    actor_lr: float | None = bounded(None, lo=0, lo_open=True, optional="arbitrator_lr")
    arbitrator_gamma: float = bounded(0.9, lo=0, hi=1, hi_open=True, paper=0.9)
    arbitrator_hidden: tuple[int, ...] = bounded((64, 128, 64), kind=INTS, lo=1)
    tau: float = bounded(0.01, lo=0, hi=1, paper=0.01)  # soft target update of the DDPG actor and critic
    normalize_weights: bool = bounded(False, kind=bool)  # w / sum(w), paper 4.1's optional constraint


class ArbitratorFields(dict):
    """Arbitrator name -> its own settings (the frozen dataclass it was registered with): a read-only dict, so
    that `TrainConfig` stays frozen and hashable and config.json records it as {name: {field: value}}."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(self.items()))

    def __reduce__(self) -> Any:  # copy and pickle without the refused __setitem__
        return type(self), (list(self.items()),)

    def _read_only(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("a config's arbitrator settings are read-only; make another with config.replace(...).")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _read_only


def _registered_defaults() -> ArbitratorFields:
    return ArbitratorFields((name, cls()) for name, cls in arbitrators.with_fields().items())


@dataclasses.dataclass(frozen=True)
class TrainConfig(_Shared):
    """Everything `make_trainer` needs besides the environment: `_Shared`'s fields, every arbitrator's own
    settings (`arbitrators`), then these.

    The run is step-based inside the scan (docs/deviations.md, "Step-based epochs"): every epoch
    is `train_steps_per_epoch` learning env steps followed by `test_episodes`
    greedy episodes (no exploration, no learning), run in parallel. Each field
    declares its type and range (`gracias_jax.fields.bounded`), as each arbitrator's settings do;
    `make_config` checks them, then the relations between fields (`_check_relations`).
    """

    # Every registered arbitrator's own settings, by its name (GM-Q reads "equal"'s whatever `arbitrator` is);
    # `fields_of` reads them, `make_config(**{"td3.policy_delay": 3})` and `--set td3.policy_delay=3` set them.
    arbitrators: ArbitratorFields = dataclasses.field(default_factory=_registered_defaults)

    # Learning-rate schedules. "two_timescale": lr / (1 + t / lr_decay_steps) ** exponent with
    # module_lr_exponent < arbitrator_lr_exponent <= 1, which satisfies the paper's Assumption 1.
    lr_schedule: str = bounded("constant", kind=str, choices=LR_SCHEDULES)
    lr_decay_steps: int = bounded(10_000, kind=int, lo=1)
    module_lr_exponent: float = bounded(0.6)
    arbitrator_lr_exponent: float = bounded(1.0)

    # Pre-trained modules: frozen[i] keeps module i's parameters fixed (load them with
    # `gracias_jax.checkpoint.load_module`). Empty means no module is frozen.
    frozen_modules: tuple[bool, ...] = bounded((), kind=BOOLS)

    def fields_of(self, arbitrator: str) -> Any:
        """Arbitrator `arbitrator`'s own settings (an instance of the dataclass it was registered with); its
        defaults if it was registered after this config was made."""
        held = self.arbitrators.get(arbitrator)
        if held is not None:
            return held
        cls = arbitrators.with_fields().get(arbitrator)
        if cls is None:
            raise ValueError(f"arbitrator {arbitrator!r} has no settings (register it with fields=...).")
        return cls()

    def __getattr__(self, name: str) -> Any:
        """The flat names of before (`FLAT_NAMES`), read: `config.td3_policy_delay` is `config.fields_of("td3")
        .policy_delay`. Only names that are no field reach here."""
        dotted = FLAT_NAMES.get(name)
        if dotted is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        arbitrator, field = dotted.split(".")
        return getattr(self.fields_of(arbitrator), field)

    def replace(self, **overrides: Any) -> TrainConfig:
        """This config with `overrides` (any key `make_config` takes), checked again."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "arbitrators"}
        nested = {name: dataclasses.asdict(own) for name, own in self.arbitrators.items()}
        for name, own in _nested(overrides.pop("arbitrators", None)).items():
            nested[name] = {**nested.get(name, {}), **own}
        return make_config(**{**values, "arbitrators": nested, **overrides})


# Ten times lower rates, near the authors' released code (2e-4 to 1e-3): slower here (README).
LOW_LR_PRESET: dict[str, Any] = dict(module_lr=1e-3, arbitrator_lr=1e-4)


def make_config(**overrides: Any) -> TrainConfig:
    """A validated `TrainConfig`; unknown keys or impossible values raise a one-line ValueError.

    An arbitrator's settings are `<arbitrator>.<field>` keys (`make_config(**{"td3.policy_delay": 3})`), the
    built-ins' flat names (`td3_policy_delay=3`, `FLAT_NAMES`), or one `arbitrators={"td3": {"policy_delay":
    3}}` (config.json's form; a key of the other two wins over it)."""
    given = _by_field(overrides)
    settings = {name: checks(cls) for name, cls in arbitrators.with_fields().items()}
    shared_names = [f.name for f in dataclasses.fields(TrainConfig) if f.name != "arbitrators"]

    def known(key: str) -> bool:
        name, _, field = key.partition(".")
        return field in settings.get(name, {}) if field else key in shared_names

    unknown = sorted(given_key for key, (given_key, _) in given.items() if not known(key))
    if unknown:
        valid = shared_names + [f"{name}.{f}" for name, own in settings.items() for f in own]
        raise ValueError(
            f"Unknown config key(s) {unknown}; valid keys: {', '.join(sorted(valid))} (an arbitrator's "
            "own: <arbitrator>.<field>, declared with gracias_jax.arbitrators.register(..., fields=))."
        )
    shared = {key: value for key, (_, value) in given.items() if "." not in key}
    own: dict[str, dict[str, Any]] = {name: {} for name in settings}
    for key, (given_key, value) in given.items():
        name, _, field = key.partition(".")
        if field:  # checked under the name it was given by, as TrainConfig's own fields are
            try:
                own[name][field] = check_value(given_key, settings[name][field], value)
            except FieldError as e:
                raise FieldError(f"{_PREFIX}{e}") from None
    own_fields = ArbitratorFields((name, cls(**own[name])) for name, cls in arbitrators.with_fields().items())
    config = TrainConfig(**checked_values(TrainConfig, shared, _PREFIX), arbitrators=own_fields)
    validate(config, _PREFIX)
    _check_relations(config)
    return config


_PREFIX = "Invalid config: "


def canonical_key(key: str) -> str:
    """The name a `make_config` key stands for: `<arbitrator>.<field>` for a flat name of before, else itself."""
    return FLAT_NAMES.get(key, key)


def field_checks() -> dict[str, Check]:
    """Every key `make_config` takes, with the `Check` of the field it names: `TrainConfig`'s fields, each
    registered arbitrator's settings as `<arbitrator>.<field>`, and the flat names of before."""
    out = {name: check for name, check in checks(TrainConfig).items()}
    for name, cls in arbitrators.with_fields().items():
        out.update({f"{name}.{field}": check for field, check in checks(cls).items()})
    out.update({flat: out[dotted] for flat, dotted in FLAT_NAMES.items() if dotted in out})
    return out


def parse_overrides(texts: dict[str, str]) -> dict[str, Any]:
    """`--set KEY=VALUE` texts converted by the declared type of the field each key names (`field_checks`);
    unknown keys stay text, for `make_config` to refuse with its list of valid keys."""
    known = field_checks()
    return {k: from_text(known[k], k, v) if k in known else v for k, v in texts.items()}


def _nested(value: Any) -> dict[str, dict[str, Any]]:
    """`arbitrators=` as {name: {field: value}}: a record's JSON object, or a config's own (dataclasses)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(
        isinstance(v, Mapping) or dataclasses.is_dataclass(v) for v in value.values()
    ):
        raise ValueError(
            f"{_PREFIX}arbitrators must map each arbitrator to its settings {{field: value}}, got {value!r}."
        )
    return {
        str(name): {f.name: getattr(v, f.name) for f in dataclasses.fields(v)}
        if dataclasses.is_dataclass(v)
        else dict(v)
        for name, v in value.items()
    }


def _by_field(overrides: dict[str, Any]) -> dict[str, tuple[str, Any]]:
    """The field each key names (`canonical_key`) -> (the key as given, its value); a one-line ValueError where
    two keys name one field."""
    out = {
        f"{name}.{field}": (f"{name}.{field}", value)
        for name, own in _nested(overrides.get("arbitrators")).items()
        for field, value in own.items()
    }
    flat: dict[str, tuple[str, Any]] = {}
    for key, value in overrides.items():
        if key == "arbitrators":
            continue
        field = canonical_key(key)
        if field in flat:
            raise ValueError(f"{_PREFIX}{flat[field][0]} and {key} both set {field}; give one.")
        flat[field] = (key, value)
    return {**out, **flat}


def _check_relations(c: TrainConfig) -> None:
    """What no single field's range can say."""

    def fail(msg: str) -> None:
        raise ValueError(f"{_PREFIX}{msg}")

    if c.batch_size > c.buffer_size:
        fail(f"batch_size {c.batch_size} is larger than buffer_size {c.buffer_size}.")
    if c.lr_schedule == "two_timescale" and not (0.5 < c.module_lr_exponent < c.arbitrator_lr_exponent <= 1):
        fail(
            "two_timescale needs 0.5 < module_lr_exponent < arbitrator_lr_exponent <= 1 "
            "(paper Assumption 1: rates sum to infinity, squares converge, arbitrator/module -> 0); "
            f"got {c.module_lr_exponent} and {c.arbitrator_lr_exponent}."
        )
    try:
        arbitrators.check_name(c.arbitrator)
    except ValueError as e:
        fail(str(e))
    agent = AGENTS[c.agent]
    if agent.arbitrator is not None and c.arbitrator != "ddpg":
        choosers = ", ".join(repr(a) for a in LIBRARY_AGENTS if AGENTS[a].arbitrator is None)
        fail(f"arbitrator {c.arbitrator!r} applies to agent {choosers}; agent {c.agent!r} has its own.")
    if agent.conditioned and c.replay == "prioritized" and c.preference_relabel:
        fail(
            f"agent {c.agent!r} relabels its minibatches with other preferences (preference_relabel "
            f"{c.preference_relabel}), which prioritised replay's one priority per sample cannot follow: "
            "set preference_relabel=0 or replay=uniform."
        )
    if agent.modules != "env" and any(c.frozen_modules):
        modular = [a for a in LIBRARY_AGENTS if AGENTS[a].modules == "env"]
        fail(
            f"agent {c.agent!r} has a single learner; frozen_modules applies to {', '.join(modular[:-1])} and "
            f"{modular[-1]}."
        )
