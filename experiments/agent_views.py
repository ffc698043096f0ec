"""What a sweep shows of each trained agent beyond its metrics: the map of its arbitrator's weights
over the world (figures/weight_map_<agent>.png, weight_maps.npz) and one greedy episode as a GIF
(figures/rollout_<agent>.gif)."""

from __future__ import annotations

import os
import time
from typing import Any

import jax
import numpy as np

from experiments import presets as P
from experiments import rollout, weight_map
from experiments.runs import GridResult, flat_inputs
from experiments.sweep_plan import SweepPlan
from gracias_jax.grid import run_keys


class AgentViews:
    """Draws the weight maps and GIFs of a sweep's agents; keeps their paths for summary.md."""

    def __init__(self, plan: SweepPlan) -> None:
        self.plan = plan
        self.figures: list[str] = []  # weight maps, relative to the run folder
        self.maps: dict[str, np.ndarray] = {}  # for weight_maps.npz
        self.rollouts: list[str] = []  # figures/rollout_<agent>.gif, relative to the run folder
        self.rollout_s = 0.0  # time spent recording and drawing them

    def weight_map(self, name: str, agent: Any, result: GridResult, diverged: set[tuple[int, int]]) -> None:
        plan, a = self.plan, self.plan.args
        if a.map_episodes == 0 or not agent.arbitrator.learns:
            return
        horizon = int(max(np.max(np.asarray(p.max_steps_in_episode)) for p in plan.setting_params))
        inputs = flat_inputs(a.seed + 1_000_003, a.seeds, plan.params)  # fresh keys, not the training ones
        positions, weights, alive = weight_map.rollout_runs(agent, plan.env, result.learners, inputs["params"],
                                                            inputs["key"], a.map_episodes, horizon,
                                                            plan.compiler_options)
        bounds = weight_map.bounds_of(plan.setting_params[0], positions, alive)
        maps, visits = {}, []
        for s, k in enumerate(a.settings):
            keep = [s * a.seeds + r for r in range(a.seeds) if (s, r) not in diverged]
            mean, count = weight_map.bin_weights(positions[keep], weights[keep], alive[keep], bounds)
            maps[k] = mean
            visits.append(count)
        self.maps[f"{name}_mean_weight"] = np.stack([maps[k] for k in a.settings])
        self.maps[f"{name}_visits"] = np.stack(visits)
        path = os.path.join(a.out, "figures", f"weight_map_{name}.png")
        title = (f"{P.LABELS.get(name, name)} on {a.env}: mean arbitrator weight per position "
                 f"(final greedy policy, {a.map_episodes} episodes x {a.seeds} seeds)")
        if plan.primary:
            weight_map.plot_weight_map(path, maps, plan.module_names, bounds, title,
                                       weight_map.outline_rectangles(plan.setting_params[0]))
        self.figures.append(os.path.relpath(path, a.out))

    def rollout_note(self) -> str:
        a = self.plan.args
        return (f"seed 0, setting {a.settings[rollout.rollout_setting(a.settings)]}, the final learners; at most "
                f"{a.gif_frames} frames, every k-th step of a longer episode, at {rollout.FPS} frames/s")

    def rollout_gif(self, name: str, agent: Any, result: GridResult, diverged: set[tuple[int, int]]) -> None:
        """figures/rollout_<name>.gif: one greedy episode of seed 0 on the rollout setting."""
        plan, a = self.plan, self.plan.args
        if a.gif_frames == 0:
            return
        start = time.perf_counter()
        s = rollout.rollout_setting(a.settings)
        run = s * a.seeds  # seed 0 of setting s: the run axis is setting-major
        title = rollout.rollout_title(name, a.env, a.settings[s], 0)
        if (s, 0) in diverged:
            title += " (diverged: its last finite learners)"
        path = os.path.join(a.out, "figures", f"rollout_{name}.gif")
        if plan.primary:  # a plain jit on this host's copy of the learners: nothing to share between hosts
            rollout.write_rollout_gif(a.env, plan.env, plan.setting_params[s], agent,
                                      jax.tree.map(lambda x: x[run], result.learners),
                                      run_keys(a.seed + 2_000_003, 1)[0], path, title, a.gif_frames,
                                      plan.compiler_options)  # fresh keys, not the training ones
        self.rollouts.append(os.path.relpath(path, a.out))
        self.rollout_s += time.perf_counter() - start

    def save_maps(self) -> None:
        if self.maps and self.plan.primary:
            np.savez_compressed(os.path.join(self.plan.args.out, "weight_maps.npz"), **self.maps)
