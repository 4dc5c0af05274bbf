"""The compiled kernel a pythonfmu FMU carries: its place in the resources, the manifest the
build writes beside it, and the loading at run time (one library per FMI platform).

Layout inside the FMU::

    resources/kernel/kernel.json              manifest (always written; see below)
    resources/kernel/<platform>/_vs_kernel.so the library built by build_fmu.py (e.g. linux64)

The manifest names the library of each platform, the SHA-256 of the C sources it was compiled
from (the same sources the FMU carries in its package copy) and, when there is no library, why
(``note``). An instance loads the library of the platform it runs on from its own resources
folder, so every FMU file uses its own kernel, whatever other FMU was loaded into the process
first; when that fails the instance runs on numpy and says why.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from ..core import kernel
from ..core.kernel.extension import sources_digest

#: Folder of the kernel inside resources/, and the manifest in it.
FOLDER = "kernel"
MANIFEST = "kernel.json"
#: Manifest format version.
FORMAT = 1
#: The words of the one message per instance that says what steps it (the CLI looks for them).
ON_KERNEL = "steps on the compiled kernel"
ON_NUMPY = "steps on numpy, not on the compiled kernel"


def write(resources: Path, library: Path | None, note: str,
          source_dir: Path = kernel.SOURCE_DIR) -> dict:
    """Put ``library`` (built for this platform; None: no library) and the manifest into
    ``resources/kernel``; returns the manifest."""
    folder = Path(resources) / FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    libraries = {}
    if library is not None:
        platform = kernel.platform_folder()
        (folder / platform).mkdir(exist_ok=True)
        shutil.copyfile(library, folder / platform / Path(library).name)
        libraries[platform] = f"{platform}/{Path(library).name}"
    manifest = {"format": FORMAT, "abi_version": kernel.ABI_VERSION, "libraries": libraries,
                "sources_sha256": sources_digest(source_dir), "note": note}
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def read(resources) -> dict | None:
    """The manifest in ``resources`` (the FMU's resources folder), or None if there is none."""
    path = Path(resources or ".") / FOLDER / MANIFEST
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def load(resources):
    """(library, where) or (None, why not): the kernel library this FMU carries for the
    platform of this process, loaded and checked (``kernel.load_library``)."""
    try:
        manifest = read(resources)
    except (OSError, ValueError) as exc:
        return None, f"its kernel manifest resources/{FOLDER}/{MANIFEST} is unreadable ({exc})"
    if manifest is None:
        return None, f"it carries no resources/{FOLDER}/{MANIFEST} (built without the kernel)"
    libraries = manifest.get("libraries") or {}
    if not libraries:
        return None, f"it was built without it ({manifest.get('note') or 'no reason recorded'})"
    platform = kernel.platform_folder()
    if platform not in libraries:
        return None, (f"it carries the kernel for {', '.join(sorted(libraries))}, not for this "
                      f"platform ({platform})")
    relative = f"{FOLDER}/{libraries[platform]}"
    try:
        return kernel.load_library(Path(resources) / relative), f"resources/{relative}"
    except kernel.KernelUnavailableError as exc:
        return None, f"resources/{relative} cannot be used here: {exc}"


def describe(manifest: dict | None) -> str:
    """One line on what a manifest says (the build output)."""
    if manifest is None:
        return "no compiled kernel: runs on numpy"
    libraries = manifest.get("libraries") or {}
    if libraries:
        return f"carries the compiled kernel for {', '.join(sorted(libraries))}"
    return f"no compiled kernel, runs on numpy: {manifest.get('note')}"


def backend_of_message(text: str) -> str | None:
    """"c" or "numpy" if ``text`` is an instance's message about what steps it, else None."""
    if ON_KERNEL in text:
        return "c"
    if ON_NUMPY in text:
        return "numpy"
    return None
