"""The shield layer: the rule (``rule``), the table/cursor runtime (``runtime``, stdlib + numpy),
synthesis (``synthesis``: ``synthesize`` and the ``Synthesizer``), the online shield
(``online``), protocols and the default count store. Submodules are imported on demand, so
``import ltlshield.shield.runtime`` stays light."""

__all__ = [
    "export",
    "fileformat",
    "online",
    "online_file",
    "protocols",
    "rule",
    "runtime",
    "store",
    "synthesis",
    "table",
]
