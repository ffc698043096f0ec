"""The agents by name: the one table that the config, the trainer, the sweep and its report ask.

Pure Python (it imports nothing of JAX), so the sweep reads it before JAX starts:

    from gracias_jax.agents import AGENTS
    AGENTS["gmq"].arbitrator, AGENTS["gracias_td3"].config_fields, AGENTS["ddqn"].label

| name        | modules (input, reward)       | arbitrator (`gracias_jax.arbitrators`)             |
|-------------|-------------------------------|----------------------------------------------------|
| gracias     | env modules (phi_i, r_i)      | `config.arbitrator`: ddpg (default), td3, sac, ... |
| gracias_td3 | env modules                   | td3 (the sweep's name for gracias with it)         |
| gracias_sac | env modules                   | sac                                                |
| gmq         | env modules                   | equal: w = 1, epsilon-greedy on Q_joint            |
| arbiq       | env modules                   | arbiq: DQN over module indices, w one-hot          |
| ddqn        | one net (full obs, global r)  | equal: w = 1, epsilon-greedy                       |
| gracias_lfs | env modules                   | as gracias, learning from scratch (paper 5.4)      |
| solo        | module i alone (phi_i, r_i)   | equal: w = 1, epsilon-greedy (pre-training)        |
| gracias_pc  | env modules                   | as gracias, on (s, omega): one for every preference |
| arbiq_pc    | env modules                   | arbiq on (s, omega)                                |
| ddqn_pc     | one net on (full obs, omega)  | equal: w = 1, epsilon-greedy                       |

The `_pc` agents are conditioned on the preference (`gracias_jax.preference`): on an MO domain omega is drawn
per training episode and the global reward is omega . r; omega reaches the arbitrator and DDQN's net, never a
module. One training serves every preference (the sweep's `--preset conditioned`).

`make_config(agent=...)` takes the library's own agents (those with no `base`); a sweep variant is its
base's config with its arbitrator set (`config_fields`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

# Where an agent's Q-learners come from (`gracias_jax.agent.make_agent` builds them):
# "env": one per env module on its (phi_i, r_i); "full": one on the full observation and the global
# reward; "one": env module `TrainConfig.solo_module` alone on its (phi_i, r_i).
Modules = Literal["env", "full", "one"]


@dataclass(frozen=True)
class AgentSpec:
    name: str
    label: str  # in tables, figures and summary.md
    modules: Modules
    arbitrator: str | None  # its arbitrator by name; None: `TrainConfig.arbitrator` picks it (GRACIAS's)
    color: str  # its curves' colour in the figures
    base: str | None = None  # the library agent this sweep variant trains as; None: it is one
    from_scratch: bool = False  # a pre-trained preset's frozen modules do not apply (GRACIAS-LFS)
    in_sweep: bool = True  # False: the sweep runs it only to pre-train modules (solo)
    conditioned: bool = False  # on the preference, drawn per episode (`gracias_jax.preference`): MO domains only

    @property
    def trains_as(self) -> str:
        """Its `TrainConfig.agent`."""
        return self.base or self.name

    @property
    def config_fields(self) -> dict[str, str]:
        """The `TrainConfig` fields that make this agent: a variant sets its base's arbitrator."""
        if self.base is None or self.arbitrator is None:
            return {"agent": self.trains_as}
        return {"agent": self.base, "arbitrator": self.arbitrator}

    @property
    def takes_pretrained(self) -> bool:
        """Built from the env's modules, so the pre-trained presets freeze some of them."""
        return self.modules == "env" and not self.from_scratch

    def num_nets(self, env_modules: int) -> int:
        """How many module Q-learners it has on an env of `env_modules` modules."""
        return env_modules if self.modules == "env" else 1


AGENTS: dict[str, AgentSpec] = {
    a.name: a
    for a in (
        AgentSpec("gracias", "GRACIAS", "env", None, "tab:red"),
        AgentSpec("gracias_td3", "GRACIAS (TD3)", "env", "td3", "tab:brown", base="gracias"),
        AgentSpec("gracias_sac", "GRACIAS (SAC)", "env", "sac", "tab:pink", base="gracias"),
        AgentSpec("gmq", "GM-Q", "env", "equal", "tab:blue"),
        AgentSpec("arbiq", "Arbi-Q", "env", "arbiq", "tab:green"),
        AgentSpec("ddqn", "DDQN", "full", "equal", "tab:purple"),
        # GRACIAS "learning from scratch" beside the pre-trained variants (paper 5.4, appendix D).
        AgentSpec("gracias_lfs", "GRACIAS-LFS", "env", None, "tab:orange", base="gracias", from_scratch=True),
        AgentSpec("solo", "solo", "one", "equal", "k", in_sweep=False),
        AgentSpec("gracias_pc", "GRACIAS-PC", "env", None, "tab:olive", conditioned=True),
        AgentSpec("arbiq_pc", "Arbi-Q-PC", "env", "arbiq", "tab:cyan", conditioned=True),
        AgentSpec("ddqn_pc", "DDQN-PC", "full", "equal", "tab:gray", conditioned=True),
    )
}

LIBRARY_AGENTS = tuple(n for n, a in AGENTS.items() if a.base is None)  # what `TrainConfig.agent` takes
SWEEP_AGENTS = tuple(n for n, a in AGENTS.items() if a.in_sweep)  # what the sweep's --agents takes


def label_of(name: str) -> str:
    """The agent's label; "<agent>:<variant>" (a view of an agent's learners, e.g. the conditioned preset's
    "gracias_pc:w=omega") as "<its label> (<variant>)"; an unknown name (a run folder's own) as it is."""
    base, _, variant = name.partition(":")
    if variant and base in AGENTS:
        return f"{AGENTS[base].label} ({variant})"
    return AGENTS[name].label if name in AGENTS else name
