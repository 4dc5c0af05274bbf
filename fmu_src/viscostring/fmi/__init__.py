"""Generic FMI 2.0 co-simulation machinery: one variable table per FMU drives the slave's
registration, the modelDescription, the documentation page and the README table.

Nothing here imports pythonfmu except ``slave`` (runtime base class) and ``build`` (the builder),
so the table, XML and documentation code also works where pythonfmu is not installed.
"""
