"""CoM-Jacobian redundancy resolution in double support: the solver (:mod:`.com_ik`), its
records (:mod:`.ik_state`), the damped inverse (:mod:`.damped`, the numpy reference) and
the compiled kernels of the solve (:mod:`.kernels`)."""
