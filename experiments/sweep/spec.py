"""The sweep's spec record: the frozen `SweepSpec` that every stage after the command line reads (never the
argparse Namespace), what config.json records of it under "spec", and that record read back.

A spec is made from the command line (experiments.sweep.flags) or from a folder's record (`from_record`, for
`--resume DIR`), and checked field by field either way (a SpecError names the field). `identity` is what
changes the numbers and `differences` names what differs between two specs, so that a sweep into a folder that
holds another record is refused before anything there is written. A record written before a field existed reads
as what it meant then (`_ADDED`), and a --set key by the name it stands for (`typed_set`). The record is pure
Python (`gracias_jax.fields` imports jax but does not start it): one that does not parse is refused before JAX
starts. A spec never holds a "default"; what follows from its fields (`num_epochs`, the domain's config
defaults, the typed `--env-set` values) is a property.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import types
from typing import Any

from experiments import presets as P
from gracias_jax import fields
from gracias_jax.agents import AGENTS, SWEEP_AGENTS
from gracias_jax.fields import INTS, FieldError, bounded

RESERVED_KEYS = ("agent", "solo_module", "num_epochs", "frozen_modules")  # decided by the sweep itself

# The fields that may differ between a folder's record and the command that goes on with it: where the
# outputs go and how the run is shown, spread and cached, never what it computes.
RUNTIME = ("out", "quiet", "devices", "distributed", "cache_dir", "tensorboard", "command")
_PROCESS = ("resumed", "debug_kill_after_checkpoints")  # this process's, not recorded
PAIRS = ("set", "env_set", "domain_set")  # KEY -> value fields: JSON objects in the record
# Fields added since records were first written: what an older record means.
_ADDED = {"domain_set": {}, "tensorboard": ""}


class SpecError(FieldError):
    """A sweep record that does not parse or does not fit; one line naming the field."""


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    # What changes the numbers: compared field by field with the record of the folder it writes into.
    preset: str = bounded(kind=str, choices=tuple(P.PRESETS))
    env: str = bounded(kind=str)
    agents: tuple[str, ...] = dataclasses.field()  # of SWEEP_AGENTS (no `bounded` kind for these three)
    settings: tuple[int, ...] = bounded(kind=INTS, lo=1)
    episodes: int = bounded(kind=int, lo=P.EPISODES_PER_EPOCH)
    seeds: int = bounded(kind=int, lo=1)
    seed: int = bounded(kind=int, lo=0)
    steps_per_epoch: int = bounded(kind=int, lo=1)
    test_episodes: int = bounded(kind=int, lo=1)
    set: tuple[tuple[str, Any], ...] = dataclasses.field()  # --set, typed by the fields it names (`typed_set`)
    env_set: tuple[tuple[str, str], ...] = dataclasses.field()  # --env-set as given, by key (typed: env_overrides)
    # A host-games domain's own flags (experiments.host_domains), by dest, sorted; () for a vector domain.
    domain_set: tuple[tuple[str, Any], ...] = dataclasses.field()
    pretrain_module: int = bounded(kind=int, lo=0)  # index; used by the pretrained-one preset only
    pretrain_episodes: int = bounded(kind=int, lo=P.EPISODES_PER_EPOCH)
    map_episodes: int = bounded(kind=int, lo=0)
    gif_frames: int = bounded(kind=int, lo=0)
    fast_compile: bool = bounded(kind=bool)  # other XLA fusions: other float rounding
    checkpoint_every: int = bounded(kind=int, lo=0)
    # RUNTIME: recorded, not compared.
    out: str = bounded(kind=str)
    quiet: bool = bounded(kind=bool)
    devices: int = bounded(kind=int, lo=1)
    distributed: bool = bounded(kind=bool)
    cache_dir: str = dataclasses.field()  # "" turns the cache off
    tensorboard: str = dataclasses.field()  # --tensorboard DIR, each run's event files; "" writes none
    command: str = bounded(kind=str)
    # This process's: not recorded.
    resumed: bool = False  # go on from the folder's checkpoints, write nothing before they are all read
    debug_kill_after_checkpoints: int = 0

    def __post_init__(self) -> None:
        for name, check in fields.checks(self).items():
            try:
                fields.check_value(name, check, getattr(self, name))
            except FieldError as e:
                raise SpecError(str(e)) from None
        if not isinstance(self.cache_dir, str):
            raise SpecError(f"cache_dir must be a path or '' (no cache), got {self.cache_dir!r}.")
        if not isinstance(self.tensorboard, str):
            raise SpecError(f"tensorboard must be a path or '' (no event files), got {self.tensorboard!r}.")
        if not self.settings:
            raise SpecError("settings must name at least one reward setting, got ().")
        names = self.agents
        if (
            not isinstance(names, tuple)
            or not names
            or not all(isinstance(a, str) and a in SWEEP_AGENTS for a in names)
        ):
            raise SpecError(f"agents must be a non-empty tuple of names from {', '.join(SWEEP_AGENTS)}, got {names!r}.")
        for name in PAIRS:
            pairs = getattr(self, name)
            if not isinstance(pairs, tuple) or not all(
                isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) for p in pairs
            ):
                raise SpecError(f"{name} must be KEY -> value pairs, got {pairs!r}.")
        if not all(isinstance(v, str) for _, v in self.env_set):
            raise SpecError(f"env_set must map keys to the texts given to --env-set, got {dict(self.env_set)!r}.")
        problem = cross_check(
            self.preset, self.agents, self.episodes, self.pretrain_episodes, self.gif_frames, [k for k, _ in self.set]
        )
        if problem:
            raise SpecError(f"{problem[0]}: {problem[1]}")
        if typed_set(self.set) != self.set:
            raise SpecError(
                f"set must be sorted KEY -> value pairs typed by TrainConfig (typed_set), got {self.set!r}."
            )

    # -------------------------------------------------------------------------------- what follows

    @property
    def num_epochs(self) -> int:
        return P.num_epochs(self.episodes)

    @property
    def pretrain_epochs(self) -> int:
        return P.num_epochs(self.pretrain_episodes)

    @property
    def overrides(self) -> dict[str, Any]:
        """TrainConfig fields of every agent: the domain's measured defaults (its PROTOCOL.config), then --set,
        each by the name it stands for (`config.canonical_key`). Imports the domain (starts JAX)."""
        from gracias_jax.config import canonical_key

        return {**{canonical_key(k): v for k, v in P.protocol(self.env).config.items()}, **dict(self.set)}

    @property
    def domain_flags(self) -> dict[str, Any]:
        return dict(self.domain_set)

    @functools.cached_property
    def env_overrides(self) -> dict[str, Any]:
        """--env-set typed by the domain's params fields, once (the plan builds the env and every setting from
        it). Imports the domain (starts JAX)."""
        import envs

        return types.MappingProxyType(envs.parse_overrides(self.env, dict(self.env_set)))

    # -------------------------------------------------------------------------------- the record

    def record(self) -> dict[str, Any]:
        """config.json's "spec": plain JSON (tuples as lists, --set and --env-set as objects)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name in _PROCESS:
                continue
            value = getattr(self, f.name)
            out[f.name] = {k: _plain(v) for k, v in value} if f.name in PAIRS else _plain(value)
        return out


def identity(spec: SweepSpec) -> dict[str, Any]:
    """The recorded fields that change the numbers."""
    return {k: v for k, v in spec.record().items() if k not in RUNTIME}


def from_record(record: Any, **runtime: Any) -> SweepSpec:
    """The spec that `record` (config.json's "spec") describes, with `runtime` (RUNTIME and this process's
    fields) taken from the command at hand where given; a SpecError naming the field if it does not parse."""
    if record is None:
        raise SpecError("spec is missing (a folder of another command, or of a version before the record).")
    if not isinstance(record, dict):
        raise SpecError(f"spec must be a JSON object of the sweep's fields, got {type(record).__name__}.")
    names = [f.name for f in dataclasses.fields(SweepSpec) if f.name not in _PROCESS]
    unknown = sorted(set(record) - set(names))
    if unknown:
        raise SpecError(
            f"spec.{unknown[0]} is not a field of this version's sweep record (fields: {', '.join(names)})."
        )
    values: dict[str, Any] = {}
    for name in names:
        if name in runtime:
            continue
        if name not in record and name not in _ADDED:
            raise SpecError(f"spec.{name} is missing.")
        value = record.get(name, _ADDED.get(name))
        if name in PAIRS:
            if not isinstance(value, dict):
                raise SpecError(f"spec.{name} must be a JSON object of KEY -> value, got {value!r}.")
            value = tuple(sorted((str(k), _tuples(v)) for k, v in value.items()))
        values[name] = _tuples(value)
    try:
        values["set"] = typed_set(values["set"])
        return SweepSpec(**values, **runtime)
    except SpecError as e:
        raise SpecError(f"spec.{e}") from None


def differences(there: SweepSpec, here: SweepSpec) -> list[str]:
    """'field (A there, B here)' for each number-changing field that differs; the PAIRS fields by key."""
    a, b = identity(there), identity(here)
    out = []
    for name in a:
        if name in PAIRS:
            for key in sorted(set(a[name]) | set(b[name])):
                x, y = a[name].get(key, "unset"), b[name].get(key, "unset")
                if x != y:
                    out.append(f"{name}.{key} ({x} there, {y} here)")
        elif a[name] != b[name]:
            out.append(f"{name} ({_show(a[name])} there, {_show(b[name])} here)")
    return out


def typed_set(pairs: Any) -> tuple[tuple[str, Any], ...]:
    """--set KEY -> value pairs with each value checked and normalised by the field its key names (ints of
    float fields as floats, lists as tuples), sorted by key: equal numbers give equal specs. A key is the
    name it stands for (`config.canonical_key`: `td3_policy_delay`, as a record before issue 37 has it, is
    `td3.policy_delay`; of two keys for one field the later wins, as for a repeated --set). Unknown keys stay
    as they are, for `make_config` to refuse with its list of valid keys."""
    from gracias_jax.config import canonical_key, field_checks  # imports jax, but does not start it

    known, values = field_checks(), {}
    try:
        for key, value in dict(pairs).items():
            value = _tuples(value)
            values[canonical_key(key)] = fields.check_value(key, known[key], value) if key in known else value
    except FieldError as e:
        raise SpecError(f"set.{e}") from None
    return tuple(sorted(values.items()))


def cross_check(
    preset: str,
    agents: tuple[str, ...],
    episodes: int | None,
    pretrain_episodes: int | None,
    gif_frames: int,
    set_keys: list[str],
) -> tuple[str, str] | None:
    """(field, why) for what no single field's range says (the command line and a record both go through
    here); None if fine."""
    for name, n in (("episodes", episodes), ("pretrain_episodes", pretrain_episodes)):
        try:
            if n is not None:
                P.num_epochs(n)
        except ValueError as e:
            return name, str(e) if name == "episodes" else str(e).replace("--episodes", "--pretrain-episodes")
    if gif_frames == 1:
        return "gif_frames", "--gif-frames must be 0 (no GIFs) or at least 2 (the first and the last state)"
    if any(AGENTS[a].from_scratch for a in agents) and P.PRESETS[preset].pretrain == "none":
        return "agents", (
            "gracias_lfs (GRACIAS learning from scratch) only differs from gracias in the "
            "pretrained-one and pretrained-all presets"
        )
    reserved = sorted(set(set_keys) & set(RESERVED_KEYS))
    if reserved:
        return "set", f"--set {', '.join(reserved)}: decided by the sweep (use --agents / --episodes / the preset)"
    return None


def _plain(x: Any) -> Any:
    return [_plain(v) for v in x] if isinstance(x, (tuple, list)) else x


def _tuples(x: Any) -> Any:
    """JSON's lists back as the spec's (and TrainConfig's) tuples."""
    return tuple(_tuples(v) for v in x) if isinstance(x, list) else x


def _show(x: Any) -> str:
    return ",".join(map(str, x)) if isinstance(x, list) else str(x)


def read_record(folder: str) -> dict[str, Any] | None:
    """FOLDER/config.json as JSON, or None where there is none (or it is not a JSON object)."""
    try:
        with open(os.path.join(folder, "config.json")) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None
