"""Abstract MDPs learned from counts: counts files, estimation, confidence intervals, export."""
