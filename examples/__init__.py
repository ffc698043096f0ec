"""Worked examples: complete domains written outside `envs/` (docs/own_domain.md)."""
