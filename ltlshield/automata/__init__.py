"""Deterministic safety automata: translation from LTL, minimization, HOA, DOT, JSON."""
