"""Experiments: importable functions behind thin CLIs (Monte Carlo, statistics, Pareto, reproduce)."""
