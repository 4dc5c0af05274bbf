"""Native FMI 2.0 co-simulation FMUs: the FMI layer written once in C (``c/vs_*.c``), one
``c/models/<Model>/model.c`` per model, the variable table generated into C from the Python
table (``codegen``), and the build through fmpy's CMake project (``build``).

A native FMU needs no Python at run time and is also a source FMU: its ``sources/`` folder holds
every C file, listed in the modelDescription's <SourceFiles>.
"""
