"""``OnlineShield`` moved to ``ltlshield.shield.online``; this module keeps the old import path."""

from __future__ import annotations

from ltlshield.shield.online import OnlineCursor, OnlineShield, Resynthesis

__all__ = ["OnlineCursor", "OnlineShield", "Resynthesis"]
