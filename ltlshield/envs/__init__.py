"""Environments: the Grid-world case study."""
