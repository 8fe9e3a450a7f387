"""The closed loop outside armcosim's Python loop: a controller FMU, an SSP package and a
container FMU that run the gateway's controller against the arm FMU in any FMI master.

:mod:`.controller` builds the controller FMU of one run configuration (its variable
table, its generated headers, the FMU), :mod:`.master` is a minimal FMI master that
steps the two FMUs in the gateway's order of operations, :mod:`.ssp` writes and runs
the ``.ssp`` package and :mod:`.container` the container FMU.
"""
