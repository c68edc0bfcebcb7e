"""Planning: the potential fields, the compiled APF/IAPF loop, ``plan`` and the RRT fallback."""
