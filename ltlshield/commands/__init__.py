"""CLI subcommands, one module each (imported lazily by ltlshield.cli)."""
