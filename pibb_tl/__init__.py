"""pibb-tl: temporal-logic guided motion primitives (filled in as modules land)."""
