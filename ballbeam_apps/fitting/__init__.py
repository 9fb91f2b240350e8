"""``ballbeam fit``: a bench file fitted to a firmware log (in progress)."""
