"""Shipped sweep files (``vslog sweep NAME`` or ``vslog sweep vslog/sweeps/NAME.toml``; docs/sweeps.md)."""
