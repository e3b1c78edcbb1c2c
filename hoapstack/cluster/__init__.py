"""Many runs at once: executors beyond the local pool (Ray) and sweeps over training settings."""
