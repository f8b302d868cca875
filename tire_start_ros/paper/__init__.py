"""Reproduction of the seed paper's results (Figures 3-6 and its normal-vs-adverse claims)."""
