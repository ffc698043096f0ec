"""The agent: K module Q-learners, an arbitrator, and how they pick an action (all domains).

    agent = make_agent(config, env, example_obs)
    w, action = agent.act(learners, obs, key, epsilon)   # one state; epsilon = 0 is greedy
    w, action = agent.act(learners, obs, key, epsilon, agent.preference(env_params))   # GM-Q's w = the preference

Which modules and which arbitrator each agent has is its entry in `gracias_jax.agents.AGENTS`.
The executed action is argmax_a sum_i w_i Q_i(phi_i(s), a) (`joint_action`); the arbitrator
decides w (and explores on it), or, if it `explores_actions`, the agent is epsilon-greedy on actions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax import arbitrators
from gracias_jax.agents import AGENTS
from gracias_jax.arbitrators.base import Arbitrator, exploration_draws
from gracias_jax.config import TrainConfig
from gracias_jax.learners import QLearner, QState, learning_rates
from gracias_jax.networks import stack_module_obs


def arbitrator_name(config: TrainConfig) -> str:
    """The agent's own arbitrator, or GRACIAS's choice (`config.arbitrator`)."""
    return AGENTS[config.agent].arbitrator or config.arbitrator


@struct.dataclass
class Learners:
    modules: QState
    arbitrator: Any  # the arbitrator's state (DDPGState, QState for Arbi-Q, ...); None for w = 1


@dataclass(frozen=True)
class Agent:
    """The static description of an agent on an environment, shared by act, update and test."""

    config: TrainConfig
    env: Any
    modules: QLearner
    arbitrator: Arbitrator
    module_obs: Callable[[Any], jax.Array]  # Observation -> [K, D]
    module_rewards: Callable[[jax.Array, jax.Array], jax.Array]  # (r, info["module_rewards"]) -> [K]
    param_rng: str | None = None  # the PRNG the parameters are drawn with ("rbg": XLA's); None: the key's own

    @property
    def num_modules(self) -> int:
        return self.modules.num_nets

    @property
    def conditioned(self) -> bool:
        """Conditioned on a preference drawn per episode (`gracias_jax.preference`): its env is `Conditioned`."""
        return AGENTS[self.config.agent].conditioned

    def preference(self, env_params: Any) -> jax.Array | None:
        """What `act` is given as the preference: the env's (`env.preference(env_params)`) for an arbitrator that
        `uses_preference`, None for every other (so their programs are what they were)."""
        if not getattr(self.arbitrator, "uses_preference", False):
            return None
        hook = getattr(self.env, "preference", None)
        return None if hook is None else hook(env_params)

    def act(
        self, learners: Learners, obs: Any, key: jax.Array, epsilon: jax.Array, preference: jax.Array | None = None
    ) -> tuple[jax.Array, jax.Array]:
        """(w [K], action) for one state; epsilon = 0 is the greedy test policy. `preference` (`self.preference`)
        reaches the arbitrator alone, never the modules."""
        q = self.modules.q_values(learners.modules.params, self.module_obs(obs))  # [K, A]
        if getattr(self.arbitrator, "uses_preference", False):
            # the Arbitrator protocol has no preference: only an arbitrator that declares uses_preference takes it
            w = self.arbitrator.act(learners.arbitrator, obs.arbitrator, key, epsilon, preference)  # type: ignore[call-arg]
        else:
            w = self.arbitrator.act(learners.arbitrator, obs.arbitrator, key, epsilon)
        action = joint_action(w, q)  # one-hot w: the chosen module's action (paper Proposition 1)
        if self.arbitrator.explores_actions:  # w = 1 (Proposition 2): epsilon-greedy on the actions
            coin, u = exploration_draws(key, self.num_modules)
            random_action = jnp.floor(u[0] * q.shape[-1]).astype(jnp.int32)
            action = jnp.where(coin < epsilon, random_action, action)
        return w, action


def joint_action(w: jax.Array, q: jax.Array) -> jax.Array:
    """a* = argmax_a Q_joint(s, a; w) = argmax_a sum_i w_i Q_i(phi_i(s), a) (paper 4.1).

    An all-zero w (noise clipped at 0, a saturated actor) makes every action tie, and argmax
    would always pick action 0; it counts as equal weights instead: GM-Q's action, the limit
    of w = c * 1 as c -> 0 (Proposition 2). Replay still stores the w that was executed."""
    w = jnp.where(jnp.any(w != 0), w, jnp.ones_like(w))
    return jnp.argmax(w @ q)


def module_rewards_for(config: TrainConfig, env: Any) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """(global r, the env's module rewards r_1..r_M) -> the reward of each of the agent's K modules."""
    c, source = config, AGENTS[config.agent].modules
    if source == "full":
        return lambda r, rs: r[None]
    if source == "one":
        if not 0 <= c.solo_module < env.num_modules:
            raise ValueError(f"solo_module {c.solo_module} is not a module of {env.name} (0..{env.num_modules - 1}).")
        return lambda r, rs: rs[c.solo_module][None]
    return lambda r, rs: rs


def check_frozen_modules(config: TrainConfig, env: Any, num_modules: int) -> None:
    if config.frozen_modules and len(config.frozen_modules) != num_modules:
        raise ValueError(
            f"frozen_modules has {len(config.frozen_modules)} entries; {env.name} has {num_modules} modules."
        )


def make_agent(config: TrainConfig, env: Any, example_obs: Any) -> Agent:
    """Pick the learners and their inputs/rewards for `config.agent` on `env`."""
    c, source = config, AGENTS[config.agent].modules
    module_rewards = module_rewards_for(c, env)
    if source == "full":
        module_obs = lambda obs: obs.full[None]
    elif source == "one":
        module_obs = lambda obs: obs.modules[c.solo_module][None]
    else:
        module_obs = lambda obs: stack_module_obs(obs.modules)
    k, obs_dim = module_obs(example_obs).shape
    modules, arbitrator = make_learners(c, env, k, obs_dim, example_obs.arbitrator.shape[-1])
    return Agent(c, env, modules, arbitrator, module_obs, module_rewards)


def make_learners(
    config: TrainConfig,
    env: Any,
    num_modules: int,
    obs_dim: int,
    arbitrator_dim: int,
    nets: dict[str, Any] | None = None,
    obs_shape: tuple[int, ...] = (),
) -> tuple[QLearner, Arbitrator]:
    """(the K module Q-learners, the arbitrator of `config`).

    `nets` swaps flax modules in for the MLPs of `gracias_jax.networks` (e.g. its Nature CNNs):
    "module" (one input -> Q [A]) and the arbitrator's own (DDPG's "actor" and "critic", Arbi-Q's
    "index": one input -> Q over module indices [K], ...);
    `obs_shape` is then one input's shape, and `module_hidden` / `arbitrator_hidden` are not used.
    """
    c, k, nets = config, num_modules, nets or {}
    check_frozen_modules(c, env, k)
    module_lr, _, _ = learning_rates(c)
    module_hidden = () if nets else c.module_hidden
    modules = QLearner(
        num_nets=k,
        obs_dim=obs_dim,
        num_actions=env.num_actions,
        hidden=module_hidden,
        learning_rate=module_lr,
        target_update_period=c.target_update_period,
        trainable=tuple(not f for f in c.frozen_modules),
        network=nets.get("module"),
        obs_shape=obs_shape,
    )
    return modules, arbitrators.make(arbitrator_name(c), c, k, arbitrator_dim, nets, obs_shape)


def init_learners(agent: Agent, k_modules: jax.Array, k_arbitrator: jax.Array, pretrained: dict[int, Any]) -> Learners:
    if agent.param_rng is not None:  # reseed from the keys: the same layout of keys for every agent
        k_modules, k_arbitrator = (
            jax.random.wrap_key_data(jax.random.bits(k, (4,), jnp.uint32), impl=agent.param_rng)
            for k in (k_modules, k_arbitrator)
        )
    modules = agent.modules.init(k_modules)
    for index, params in pretrained.items():
        modules = agent.modules.with_params(modules, index, params)
    return Learners(modules, agent.arbitrator.init(k_arbitrator))


def check_pretrained(config: TrainConfig, pretrained: dict[int, Any] | None) -> dict[int, Any]:
    pretrained = dict(pretrained or {})
    missing = [i for i, f in enumerate(config.frozen_modules) if f and i not in pretrained]
    if missing:
        raise ValueError(f"modules {missing} are frozen but no pre-trained parameters were given for them.")
    return pretrained
