"""The TOML files vslog ships: calibration scenarios, targets, sweeps and check rules, one folder each."""
