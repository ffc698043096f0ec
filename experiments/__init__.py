"""The paper's experiments (section 5, appendices C, D, F): `python -m experiments.sweep --help`."""
