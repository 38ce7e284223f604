"""Learning agents used in the case study (tabular Q-learning)."""
