"""Loss-sweep experiments: many seeded runs over loss grids, aggregated."""
