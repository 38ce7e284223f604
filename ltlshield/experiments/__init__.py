"""Experiments: the Grid-world comparison of shield configurations."""
