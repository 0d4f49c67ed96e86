"""The problem as the user writes it: TOML reading, signals, limits, identifiers and the Python builder."""
