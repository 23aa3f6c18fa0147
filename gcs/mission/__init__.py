"""Mission files: TOML into frozen dataclasses, their items, limits and exports (pure)."""
