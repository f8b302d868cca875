"""Shared leaf types that every layer may import: the parameter error and the parameter spec.

Rank 0 of the package's layers (README, "Package layout"): nothing here imports the package.
"""
