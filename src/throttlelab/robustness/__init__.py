"""Robustness assessment: Monte Carlo, parameter sweeps, faults, frequency-domain margins."""
