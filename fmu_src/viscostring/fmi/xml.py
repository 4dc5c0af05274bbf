"""modelDescription.xml (FMI 2.0 co-simulation) from a variable table.

Written completely from the table rather than patched onto pythonfmu's stock output, which has no
units, no UnitDefinitions and no InitialUnknowns. Element order follows fmi2ModelDescription.xsd.
"""

from __future__ import annotations

import datetime
from typing import Mapping, Sequence
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from .table import SI_UNITS, ModelInfo, Scalar, resolve_dependencies

#: Order of the BaseUnit exponent attributes in the FMI 2.0 schema.
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _number(value) -> str:
    """Shortest text that reads back to the same double (or the integer)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def model_description(info: ModelInfo, config: Mapping[str, int] | None = None, *,
                      guid: str, generation_tool: str,
                      generated: datetime.datetime | None = None,
                      capabilities: Mapping[str, bool] | None = None,
                      source_files: Sequence[str] = ()) -> Element:
    """The <fmiModelDescription> element for ``info`` built with ``config``.

    Parameters
    ----------
    info : ModelInfo
        The table and its header.
    config : mapping, optional
        Build options (array sizes); defaults from ``info.config``.
    guid : str
        The FMU's GUID.
    generation_tool : str
        generationTool attribute.
    generated : datetime, optional
        generationDateAndTime (default: now, UTC).
    capabilities : mapping, optional
        CoSimulation attributes replacing ``info.capabilities`` (a native build has no
        needsExecutionTool and uses the host's memory callbacks).
    source_files : sequence of str
        Files of the FMU's sources/ folder to list in <SourceFiles> (a source FMU).
    """
    scalars = info.expand(config)
    generated = generated or datetime.datetime.now(datetime.timezone.utc)
    attrib = {
        "fmiVersion": "2.0",
        "modelName": info.model_name,
        "guid": guid,
        "description": info.description,
        "generationTool": generation_tool,
        "generationDateAndTime": generated.isoformat(timespec="seconds"),
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    }
    for key in ("author", "version", "license"):
        value = getattr(info, key)
        if value:
            attrib[key] = str(value)
    root = Element("fmiModelDescription", attrib)

    cs = {"modelIdentifier": info.model_name, "canNotUseMemoryManagementFunctions": "true"}
    caps = info.capabilities if capabilities is None else capabilities
    cs.update({k: _number(bool(v)) for k, v in caps.items()})
    cosim = SubElement(root, "CoSimulation", cs)
    if source_files:
        files = SubElement(cosim, "SourceFiles")
        for name in source_files:
            SubElement(files, "File", {"name": name})

    _unit_definitions(root, scalars)

    if info.log_categories:
        cats = SubElement(root, "LogCategories")
        for name, text in info.log_categories.items():
            SubElement(cats, "Category", {"name": name, "description": text})

    if info.default_experiment:
        SubElement(root, "DefaultExperiment",
                   {k: _number(float(v)) for k, v in info.default_experiment.items()})

    variables = SubElement(root, "ModelVariables")
    for s in scalars:
        variables.append(_scalar_variable(s))

    _model_structure(root, scalars)
    return root


def to_bytes(root: Element) -> bytes:
    """Pretty-printed UTF-8 XML document."""
    return parseString(tostring(root, "utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


def _unit_definitions(root: Element, scalars: list[Scalar]) -> None:
    used = sorted({s.variable.unit for s in scalars if s.variable.unit})
    if not used:
        return
    units = SubElement(root, "UnitDefinitions")
    for name in used:
        unit = SubElement(units, "Unit", {"name": name})
        spec = SI_UNITS[name]
        if spec:
            attrib = {k: str(int(spec[k])) for k in _BASE_UNITS if k in spec}
            if "factor" in spec:
                attrib["factor"] = _number(float(spec["factor"]))
            SubElement(unit, "BaseUnit", attrib)


def _scalar_variable(s: Scalar) -> Element:
    v = s.variable
    attrib = {"name": s.name, "valueReference": str(s.value_reference),
              "description": s.description, "causality": v.causality,
              "variability": v.variability}
    if v.initial is not None:
        attrib["initial"] = v.initial
    sv = Element("ScalarVariable", attrib)
    typed = {}
    if v.unit:
        typed["unit"] = v.unit
    if v.type != "Boolean":
        # FMI min/max are inclusive: write a bound only where the table's bound is inclusive.
        if v.minimum is not None and not v.min_open:
            typed["min"] = _number(int(v.minimum) if v.type == "Integer" else float(v.minimum))
        if v.maximum is not None and not v.max_open:
            typed["max"] = _number(int(v.maximum) if v.type == "Integer" else float(v.maximum))
    if s.start is not None:
        typed["start"] = _number(s.start)
    SubElement(sv, v.type, typed)
    return sv


def _model_structure(root: Element, scalars: list[Scalar]) -> None:
    structure = SubElement(root, "ModelStructure")
    outputs = [s for s in scalars if s.variable.causality == "output"]
    if outputs:
        node = SubElement(structure, "Outputs")
        for s in outputs:
            deps = resolve_dependencies(s.variable.output_dependencies, s, scalars)
            SubElement(node, "Unknown", _unknown(s, deps))
    initial = [s for s in scalars
               if (s.variable.causality == "output" and s.variable.initial in ("approx", "calculated"))
               or s.variable.causality == "calculatedParameter"]
    if initial:
        node = SubElement(structure, "InitialUnknowns")
        for s in initial:
            spec = s.variable.initial_dependencies
            deps = None if spec is None else resolve_dependencies(spec, s, scalars)
            SubElement(node, "Unknown", _unknown(s, deps))


def _unknown(s: Scalar, deps) -> dict:
    attrib = {"index": str(s.value_reference + 1)}
    if deps is not None:
        attrib["dependencies"] = " ".join(str(d.value_reference + 1) for d in deps)
    return attrib
