"""Shipped targets (TOML): ``point``, ``pair``, ``triangle``, ``square``; see docs/targets.md."""
