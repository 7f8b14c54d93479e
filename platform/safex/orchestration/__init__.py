"""Running trials: the in-process loop, Ray actors and sweeps."""
