"""SSP 1.0 system files: a SystemSpec written as a standard archive (SystemStructure.ssd, the FMUs,
one .ssv parameter file per component) and read back, so any SSP-capable tool can run the system."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Mapping

from .system import ComponentSpec, ConnectionSpec, SystemSpec, as_bool, as_float, as_int

SSP_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
#: Annotation type of the master settings (communication step, scheme) in the SSD.
MASTER_ANNOTATION = "org.viscostring.master"
MASTER_NS = "urn:viscostring:master:1"
FMU_MIME = "application/x-fmu-sharedlibrary"

for _prefix, _uri in {**SSP_NS, "vsm": MASTER_NS}.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{SSP_NS[prefix]}}}{tag}"


def _unit_element(parent, name: str, unit) -> None:
    u = ET.SubElement(parent, _q("ssc", "Unit"), name=name)
    attrs = {}
    bu = unit.baseUnit if unit is not None else None
    if bu is not None:
        for key in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
            val = int(getattr(bu, key))
            if val:
                attrs[key] = str(val)
        if float(bu.factor) != 1.0:
            attrs["factor"] = repr(float(bu.factor))
        if float(bu.offset) != 0.0:
            attrs["offset"] = repr(float(bu.offset))
    ET.SubElement(u, _q("ssc", "BaseUnit"), attrs)


def write_ssp(system: SystemSpec, path: str | os.PathLike, fmus: Mapping[str, str | os.PathLike]) -> Path:
    """Write ``system`` as an SSP 1.0 archive.

    Parameters
    ----------
    system : SystemSpec
        Component sources are the names of FMU files inside the archive (``resources/X.fmu``).
    path : path
        The .ssp file to write (replaced atomically).
    fmus : mapping
        Archive source name -> FMU file on disk, for every distinct component source.

    Each component gets Connectors for all inputs and outputs of its FMU (with units), and its
    start values in ``resources/<component>.ssv``. The master settings (communication step and
    coupling scheme) are an annotation of type ``org.viscostring.master`` on DefaultExperiment.
    """
    from fmpy import read_model_description
    system.validate()
    path = Path(path)
    missing = sorted({c.source for c in system.components} - set(fmus))
    if missing:
        raise ValueError(f"no FMU file given for component sources {missing}")
    mds = {src: read_model_description(str(fmus[src]), validate=False) for src in fmus}
    units: dict[str, object] = {}

    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=system.name)
    if system.description:
        root.set("description", system.description)
    root.set("generationTool", "viscostring.cosim")
    sysel = ET.SubElement(root, _q("ssd", "System"), name=system.name)
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    ssv_files: dict[str, bytes] = {}
    for comp in system.components:
        md = mds[comp.source]
        variables = {v.name: v for v in md.modelVariables}
        unit_defs = {u.name: u for u in md.unitDefinitions}
        el = ET.SubElement(elements, _q("ssd", "Component"), name=comp.name, source=comp.source,
                           type=FMU_MIME)
        conns = ET.SubElement(el, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output"):
                continue
            c = ET.SubElement(conns, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            if v.description:
                c.set("description", v.description)
            if v.type == "Real":
                r = ET.SubElement(c, _q("ssc", "Real"))
                if v.unit:
                    r.set("unit", v.unit)
                    units.setdefault(v.unit, unit_defs.get(v.unit))
            elif v.type in ("Integer", "Boolean", "String"):
                ET.SubElement(c, _q("ssc", v.type))
        if comp.parameters:
            for name in comp.parameters:
                if name not in variables:
                    raise ValueError(f"component {comp.name!r}: {comp.source} has no variable {name!r}")
            res = f"resources/{comp.name}.ssv"
            ssv_files[res] = _ssv_bytes(comp, variables, unit_defs)
            binds = ET.SubElement(el, _q("ssd", "ParameterBindings"))
            ET.SubElement(binds, _q("ssd", "ParameterBinding"), source=res)
    if system.connections:
        cons = ET.SubElement(sysel, _q("ssd", "Connections"))
        for con in system.connections:
            c = ET.SubElement(cons, _q("ssd", "Connection"), startElement=con.start[0],
                              startConnector=con.start[1], endElement=con.end[0],
                              endConnector=con.end[1])
            if con.factor != 1.0 or con.offset != 0.0:
                ET.SubElement(c, _q("ssc", "LinearTransformation"), factor=repr(float(con.factor)),
                              offset=repr(float(con.offset)))
    if units:
        uel = ET.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units):
            _unit_element(uel, name, units[name])
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(system.start_time)))
    if system.stop_time is not None:
        exp.set("stopTime", repr(float(system.stop_time)))
    anns = ET.SubElement(exp, _q("ssd", "Annotations"))
    ann = ET.SubElement(anns, _q("ssc", "Annotation"), type=MASTER_ANNOTATION)
    master = ET.SubElement(ann, f"{{{MASTER_NS}}}Master", scheme=system.scheme)
    if system.step is not None:
        master.set("stepSize", repr(float(system.step)))

    ET.indent(root)
    ssd = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for name, data in ssv_files.items():
            zf.writestr(name, data)
        for src, file in fmus.items():
            zf.write(file, arcname=src)
    os.replace(tmp, path)
    return path


def _ssv_bytes(comp: ComponentSpec, variables, unit_defs) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=comp.name)
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    used_units = {}
    for name, value in comp.parameters.items():
        v = variables[name]
        kind = {"Enumeration": "Integer"}.get(v.type, v.type)
        if kind == "Real":
            text = repr(as_float(f"{comp.name}.{name}", value))
        elif kind == "Integer":
            text = str(as_int(f"{comp.name}.{name}", value))
        elif kind == "Boolean":
            text = "true" if as_bool(f"{comp.name}.{name}", value) else "false"
        else:
            text = str(value)
        p = ET.SubElement(params, _q("ssv", "Parameter"), name=name)
        e = ET.SubElement(p, _q("ssv", kind), value=text)
        if kind == "Real" and v.unit:
            e.set("unit", v.unit)
            used_units[v.unit] = unit_defs.get(v.unit)
    if used_units:
        uel = ET.SubElement(root, _q("ssv", "Units"))
        for name in sorted(used_units):
            _unit_element(uel, name, used_units[name])
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def read_ssp(path: str | os.PathLike) -> SystemSpec:
    """Read an SSP 1.0 archive written by :func:`write_ssp` (or any flat SSP of FMU components
    with parameter bindings given as .ssv files or inline parameter sets).

    The archive is extracted next to nothing: component sources stay archive-relative and the
    returned spec's ``base_dir`` points to a private extraction directory, removed at exit.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SSP file {str(path)!r} not found")
    with zipfile.ZipFile(path) as zf:
        try:
            root = ET.fromstring(zf.read("SystemStructure.ssd"))
        except KeyError:
            raise ValueError(f"{path} is not an SSP archive: no SystemStructure.ssd") from None
        sysel = root.find("ssd:System", SSP_NS)
        if sysel is None:
            raise ValueError(f"{path}: SystemStructure.ssd has no System element")
        components = []
        for el in sysel.findall("ssd:Elements/ssd:Component", SSP_NS):
            params: dict = {}
            for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", SSP_NS):
                prefix = b.get("prefix", "")
                src = b.get("source")
                sets = []
                if src is not None:
                    sets.append(ET.fromstring(zf.read(src)))
                sets += b.findall("ssd:ParameterValues/ssv:ParameterSet", SSP_NS)
                for ps in sets:
                    for p in ps.findall("ssv:Parameters/ssv:Parameter", SSP_NS):
                        name = p.get("name")
                        if prefix and name.startswith(prefix):
                            name = name[len(prefix):]
                        params[name] = _parse_ssv_value(p, f"{el.get('name')}.{name}")
            components.append(ComponentSpec(el.get("name"), el.get("source"), params))
        connections = []
        for c in sysel.findall("ssd:Connections/ssd:Connection", SSP_NS):
            if c.get("startElement") is None or c.get("endElement") is None:
                raise ValueError(f"{path}: connections to system connectors are not supported "
                                 f"({c.get('startConnector')} -> {c.get('endConnector')})")
            lt = c.find("ssc:LinearTransformation", SSP_NS)
            factor = float(lt.get("factor", 1.0)) if lt is not None else 1.0
            offset = float(lt.get("offset", 0.0)) if lt is not None else 0.0
            connections.append(ConnectionSpec((c.get("startElement"), c.get("startConnector")),
                                              (c.get("endElement"), c.get("endConnector")), factor, offset))
        start, stop, step, scheme = 0.0, None, None, "gauss-seidel"
        exp = root.find("ssd:DefaultExperiment", SSP_NS)
        if exp is not None:
            start = float(exp.get("startTime", 0.0))
            stop = float(exp.get("stopTime")) if exp.get("stopTime") is not None else None
            for ann in exp.findall("ssd:Annotations/ssc:Annotation", SSP_NS):
                if ann.get("type") == MASTER_ANNOTATION:
                    m = ann.find(f"{{{MASTER_NS}}}Master")
                    if m is not None:
                        scheme = m.get("scheme", scheme)
                        step = float(m.get("stepSize")) if m.get("stepSize") is not None else None
        base_dir = _extract_ssp(path, zf)
    spec = SystemSpec(name=root.get("name") or sysel.get("name"), components=components,
                      connections=connections, start_time=start, stop_time=stop, step=step,
                      scheme=scheme, base_dir=base_dir, description=root.get("description", ""))
    spec.validate()
    return spec


def _parse_ssv_value(p, name):
    for kind in ("Real", "Integer", "Boolean", "String", "Enumeration"):
        e = p.find(f"ssv:{kind}", SSP_NS)
        if e is not None:
            text = e.get("value")
            if kind == "Real":
                return float(text)
            if kind == "Integer":
                return int(text)
            if kind == "Boolean":
                return as_bool(name, text)
            return text
    raise ValueError(f"parameter {name}: no supported value element (Real/Integer/Boolean/String)")


_EXTRACTED: dict[tuple[str, float, int], str] = {}


def _extract_ssp(path: Path, zf: zipfile.ZipFile) -> str:
    """Extract the archive's FMUs once per (file, mtime, size) and process; cleaned at exit."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime, st.st_size)
    d = _EXTRACTED.get(key)
    if d is None or not os.path.isdir(d):
        d = tempfile.mkdtemp(prefix="viscostring_ssp_")
        for info in zf.infolist():
            if info.filename.lower().endswith(".fmu"):
                zf.extract(info, d)
        _EXTRACTED[key] = d
    return d


def _cleanup_extracted():
    for d in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)
    _EXTRACTED.clear()


atexit.register(_cleanup_extracted)
