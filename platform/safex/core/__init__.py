"""Pure numerics shared by the environments and the algorithms (numpy/torch only)."""
