"""The arbitrator seam: what every arbitrator is, and the minibatch it learns from.

An arbitrator is one frozen dataclass of pure functions (like the learners of
`gracias_jax.learners`), chosen by name from the table in `gracias_jax.arbitrators`:

    state = arbitrator.init(key)
    w = arbitrator.act(state, obs, key, epsilon)                 # phi_AR(s) -> w [K]; epsilon = 0: greedy
    state, loss = arbitrator.update(state, batch, discount, key)  # one gradient step on the global reward

`act` is the arbitrator's own exploration (noise on w for DDPG and TD3, epsilon-greedy over module
indices for Arbi-Q, the policy's own sampling for SAC); at epsilon = 0 it is the greedy test policy.
An arbitrator whose `uses_preference` is True is called `act(state, obs, key, epsilon, preference)`, with the
env's preference vector [K] (`env.preference(params)`, the MO domains' global-reward weights): GM-Q's with
`equal.weights="preference"`. Only `act` is given it: no module's input or loss ever is.
The agent then executes argmax_a sum_i w_i Q_i(phi_i(s), a) (`gracias_jax.agent.joint_action`).

Under prioritised replay (`TrainConfig.replay = "prioritized"`) `batch.importance_weights` is [B] and
`update` returns (state, loss, td [B]): its loss weighted per example by them, and the TD error of each
example, whose magnitude sets that sample's priority in the arbitrator's row of the store. An arbitrator
that returns only (state, loss) trains with uniform replay alone; prioritised replay refuses it, naming it
(`gracias_jax.replay.prioritized.check_update`). The built-ins: DDPG's critic's y - Q(s, w); TD3's and SAC's
twin critics the mean of |y - Q_1| and |y - Q_2| (both critics regress on the sample); Arbi-Q's index net
its Double-DQN TD error.

`update`'s key is new on every update, folded from the trainer's update key (`gracias_jax.loop.update`), so an
arbitrator that draws (noise, samples) needs no key of its own. TD3 and SAC ignore it: they draw from the key
their state carried before the seam gave one, which keeps their pinned numbers and their checkpoints.
On a pixel domain (`gracias_jax.families.ale`) an arbitrator's networks are its plug-in's `pixel_networks(cnn, config,
num_modules)`, built from the Nature CNNs `PixelNets` offers.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import jax
from flax import struct

from gracias_jax.networks import CNNActor, CNNCritic, NatureQNet


@struct.dataclass
class ArbitratorMinibatch:
    """The arbitrator's own minibatch [B, ...]."""

    obs: Any  # phi_AR(s)
    weights: jax.Array  # the executed w [B, K]
    reward: jax.Array  # the global reward
    terminated: jax.Array  # float 0/1
    next_obs: Any
    # [B] under prioritised replay (`gracias_jax.replay.prioritized`), else None. Given them, an arbitrator
    # weighs its critic's per-example loss by them and returns (state, loss, td [B]): the TD error whose
    # magnitude becomes each sample's new priority. Given None, it returns (state, loss), as always.
    importance_weights: Any = None
    # A preference-conditioned agent's vector rewards [B, M] (`gracias_jax.preference.relabel` consumes them before
    # the arbitrator's update, which never sees them); None otherwise.
    reward_vector: Any = None


class Arbitrator(Protocol):
    """What the trainer, the replay and the views ask of an arbitrator."""

    label: str  # its name in tables and figures, e.g. "DDPG"
    one_hot: bool  # w is a one-hot choice of one module (Arbi-Q), not a free point of [0,1]^K
    learns: bool  # False: w is fixed (GM-Q's w = 1); nothing is stored or updated for it
    explores_actions: bool  # True: the agent is epsilon-greedy on env actions, w itself never explores
    # (optional, `Traits`: False) True: `act` takes a fifth argument, the env's preference vector [K]

    def init(self, key: jax.Array) -> Any: ...
    def act(self, state: Any, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array: ...
    def update(
        self, state: Any, batch: ArbitratorMinibatch, discount: jax.Array, key: jax.Array
    ) -> tuple[Any, jax.Array] | tuple[Any, jax.Array, jax.Array]: ...  # + td [B] when weighted


class Traits:
    """The usual answers to the `Arbitrator` traits: a learnt, free w that explores itself. An
    arbitrator that inherits these names only its `label` and what differs, as class attributes."""

    label = "arbitrator"
    one_hot = False
    learns = True
    explores_actions = False
    uses_preference = False


def exploration_draws(key: jax.Array, num_modules: int) -> tuple[jax.Array, jax.Array]:
    """(coin, u [K + 1]): the uniform draws one acting step explores with, shared by every arbitrator and
    the agent's epsilon-greedy action so that an exploring step draws once (`coin < epsilon` explores)."""
    coin, *rest = jax.random.uniform(key, (num_modules + 2,))
    return coin, jax.numpy.stack(rest)


@dataclasses.dataclass(frozen=True)
class PixelNets:
    """The Nature CNNs (`gracias_jax.networks`) a pixel domain offers a plug-in's `pixel_networks`, each on the
    whole stacked screen and built with the domain's torso options (conv layers, dense width, `nn.Conv` torsos)."""

    conv: tuple
    dense: int
    lax_conv: bool

    def q(self, outputs: int) -> NatureQNet:
        """screen -> [outputs]: a Q-net over `outputs` choices (Arbi-Q's indices), or any [outputs] head (SAC's
        mean and log-std)."""
        return NatureQNet(outputs, self.dense, self.conv, self.lax_conv)

    def actor(self, num_modules: int, normalize: bool) -> CNNActor:
        """screen -> w in [0, 1]^K (DDPG's actor)."""
        return CNNActor(num_modules, normalize, self.dense, self.conv, self.lax_conv)

    def critic(self) -> CNNCritic:
        """(screen, w) -> Q (DDPG's critic)."""
        return CNNCritic(self.dense, self.conv, self.lax_conv)
