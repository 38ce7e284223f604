"""Shields: synthesis, the Mealy-machine runtime, shield.json and DOT."""
