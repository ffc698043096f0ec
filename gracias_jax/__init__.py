"""gracias-jax: modular deep RL (GRACIAS, AAMAS 2021) with the whole run in one jitted scan."""

from gracias_jax.cpu_rng import unroll_threefry_on_cpu

unroll_threefry_on_cpu()  # before anything is lowered: the same bits, faster on the CPU (gracias_jax/cpu_rng.py)

from gracias_jax.config import AGENTS, LOW_LR_PRESET, TrainConfig, make_config
from gracias_jax.agent import Learners
from gracias_jax.train import make_epoch_fns, make_train, make_train_step

__all__ = ["AGENTS", "LOW_LR_PRESET", "TrainConfig", "make_config", "make_train", "make_epoch_fns", "make_train_step", "Learners"]
