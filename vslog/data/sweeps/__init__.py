"""Shipped sweep files (``vslog sweep NAME`` or ``vslog sweep vslog/data/sweeps/NAME.toml``; docs/sweeps.md)."""
