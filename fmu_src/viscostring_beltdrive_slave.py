"""pythonfmu entry point of the BeltDrive FMU; the slave itself is ``viscostring.fmi.drive_slave``.

Build with ``python build_fmu.py --model BeltDrive``. Inside the FMU this file sits in resources/
beside a copy of the viscostring package, which ``viscostring/fmi/loader.py`` imports under a
private name (never an installed copy). The file name is unique: pythonfmu imports the slave by
file name and caches it in ``sys.modules``.
"""

import runpy
from pathlib import Path

if "slave_class" not in globals():      # pythonfmu executes this file again at every instantiation
    slave_class = runpy.run_path(str(Path(__file__).resolve().parent / "viscostring" / "fmi" / "loader.py"))["slave_class"]
BeltDrive = slave_class(globals(), "BeltDrive")
