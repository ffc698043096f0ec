"""What a sweep shows of each trained agent beyond its metrics: the map of its arbitrator's weights
over the world (figures/weight_map_<agent>.png, weight_maps.npz) and one greedy episode as a GIF
(figures/rollout_<agent>.gif)."""

from __future__ import annotations

import os
import time
from typing import Any

import jax
import numpy as np

import envs
from envs.core import ModularEnvironment
from experiments import presets as P, rollout, weight_map
from gracias_jax.agents import label_of
from gracias_jax.grids.chunked import GridResult, flat_inputs
from gracias_jax.grids.layout import run_keys


class AgentViews:
    """Draws the weight maps and GIFs of a sweep's agents; keeps their paths for summary.md."""

    def __init__(self, plan: Any) -> None:  # an experiments.sweep.plan.SweepPlan (read, not imported: a view)
        self.plan = plan
        self.figures: list[str] = []  # weight maps, relative to the run folder
        self.maps: dict[str, np.ndarray] = {}  # for weight_maps.npz
        self.rollouts: list[str] = []  # figures/rollout_<agent>.gif, relative to the run folder
        self.rollout_s = 0.0  # time spent recording and drawing them
        self.notes: list[str] = []  # one line per view the domain cannot give (summary.md, under Figures)
        env_name = plan.spec.env
        self.can_map = type(plan.env).agent_position is not ModularEnvironment.agent_position
        self.can_gif = envs.can_draw(env_name)
        if plan.spec.map_episodes and not self.can_map:
            self.notes.append(
                f"No arbitrator weight maps: {env_name}'s environment has no agent_position(state) "
                "(envs.core.ModularEnvironment), so positions are unknown."
            )
        if plan.spec.gif_frames and not self.can_gif:
            self.notes.append(f"No rollout GIFs: {env_name} exports no draw(ax, state, params) (envs/registry.py).")

    def weight_map(self, name: str, agent: Any, result: GridResult, diverged: set[tuple[int, int]]) -> None:
        plan, a = self.plan, self.plan.spec
        if a.map_episodes == 0 or not self.can_map or not agent.arbitrator.learns:
            return
        horizon = int(max(np.max(np.asarray(p.max_steps_in_episode)) for p in plan.setting_params))
        inputs = flat_inputs(a.seed + 1_000_003, a.seeds, plan.params)  # fresh keys, not the training ones
        positions, weights, alive = weight_map.rollout_runs(
            agent,
            agent.env.fixed() if agent.conditioned else plan.env,  # a conditioned agent at the params' preference
            result.learners,
            inputs["params"],
            inputs["key"],
            a.map_episodes,
            horizon,
            plan.compiler_options,
        )
        layout = getattr(envs.domain(a.env), "map_layout", None)
        bounds, walls = layout(plan.setting_params[0]) if layout else (weight_map.visited_bounds(positions, alive), [])
        maps, visits = {}, []
        for s, k in enumerate(a.settings):
            keep = [s * a.seeds + r for r in range(a.seeds) if (s, r) not in diverged]
            mean, count = weight_map.bin_weights(positions[keep], weights[keep], alive[keep], bounds)
            maps[k] = mean
            visits.append(count)
        self.maps[f"{name}_mean_weight"] = np.stack([maps[k] for k in a.settings])
        self.maps[f"{name}_visits"] = np.stack(visits)
        path = os.path.join(a.out, "figures", f"weight_map_{name}.png")
        title = (
            f"{label_of(name)} on {a.env}: mean arbitrator weight per position "
            f"(final greedy policy, {P.plural(a.map_episodes, 'episode')} x {P.plural(a.seeds, 'seed')})"
        )
        if plan.primary:
            weight_map.plot_weight_map(path, maps, plan.module_names, bounds, title, walls)
        self.figures.append(os.path.relpath(path, a.out))

    def rollout_note(self) -> str:
        a = self.plan.spec
        return (
            f"seed 0, setting {a.settings[rollout.rollout_setting(a.settings)]}, the final learners; at most "
            f"{a.gif_frames} frames, every k-th step of a longer episode, at {rollout.FPS} frames/s"
        )

    def rollout_gif(self, name: str, agent: Any, result: GridResult, diverged: set[tuple[int, int]]) -> None:
        """figures/rollout_<name>.gif: one greedy episode of seed 0 on the rollout setting."""
        plan, a = self.plan, self.plan.spec
        if a.gif_frames == 0 or not self.can_gif:
            return
        if agent.conditioned:  # the domain's draw(ax, state, params) knows its own state, not the conditioned one
            self.notes.append(f"No rollout GIF of {label_of(name)}: the GIFs draw unconditioned agents only.")
            return
        start = time.perf_counter()
        s = rollout.rollout_setting(a.settings)
        run = s * a.seeds  # seed 0 of setting s: the run axis is setting-major
        title = rollout.rollout_title(name, a.env, a.settings[s], 0)
        if (s, 0) in diverged:
            title += " (diverged: its last finite learners)"
        path = os.path.join(a.out, "figures", f"rollout_{name}.gif")
        if plan.primary:  # a plain jit on this host's copy of the learners: nothing to share between hosts
            rollout.write_rollout_gif(
                a.env,
                plan.env,
                plan.setting_params[s],
                agent,
                jax.tree.map(lambda x: x[run], result.learners),
                run_keys(a.seed + 2_000_003, 1)[0],
                path,
                title,
                a.gif_frames,
                plan.compiler_options,
            )  # fresh keys, not the training ones
        self.rollouts.append(os.path.relpath(path, a.out))
        self.rollout_s += time.perf_counter() - start

    def save_maps(self) -> None:
        if self.maps and self.plan.primary:
            np.savez_compressed(os.path.join(self.plan.spec.out, "weight_maps.npz"), **self.maps)
