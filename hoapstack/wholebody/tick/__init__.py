"""The controller's tick: its records (:mod:`.state`), its steps as compiled kernels
(:mod:`.kernels`) and the glue that runs them for a controller (:mod:`.compiled`)."""
