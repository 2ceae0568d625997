"""Drake LeafSystems: thin adapters over the numpy/torch cores."""
