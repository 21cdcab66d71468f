"""Models: one module per system, with its controllers beside it."""
