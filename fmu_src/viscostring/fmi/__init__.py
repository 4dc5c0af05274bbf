"""Generic FMI 2.0 co-simulation machinery: one variable table per FMU drives the slave's
registration, the modelDescription, the documentation page and the README table.

Nothing here imports pythonfmu except ``slave`` (runtime base class), the two slaves built on it
(``string_slave``, ``drive_slave``) and ``build`` (the builder), so the table, XML and
documentation code also works where pythonfmu is not installed. ``loader`` (standard library
only) is what the slave scripts in an FMU run first to load the package copy beside them.
"""
