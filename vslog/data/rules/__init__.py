"""Rules files shipped with vslog (package data): ``paper.toml``, the paper's claims, the
default of ``vslog check``. See ``docs/ci.md`` for the format."""
