"""Reading a plant system from an SSP 1.0 file (System Structure and Parameterization, the
Modelica Association's standard that libcosim and OMSimulator read): a ``.ssp`` archive
(``SystemStructure.ssd`` with its FMUs under ``resources/``) or a bare ``.ssd`` beside its
FMUs.

What a plant needs of SSD is read: the top-level system's components (FMUs), their
connectors, the connections (with an ``ssc:LinearTransformation``: factor and offset), the
system's own connectors (a connection to or from one of them makes ``SYSTEM.connector``
a name the ``[plant]`` section may use for the ground acceleration, the command, a sensor
or a quantity), and Real parameter values bound to components, inline
(``ssd:ParameterValues``) or in ``.ssv`` files. The file is first validated against the
SSP 1.0 schema (the XSD fmpy ships). What it holds beyond that — nested systems, signal
dictionaries, parameter mappings, non-Real parameters or connectors, other transformations,
components that are not FMUs — is refused with a message naming it.
"""

from __future__ import annotations

import math
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.archive import check_archive, extract

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET = "application/x-ssp-parameter-set"


@dataclass(frozen=True)
class SspComponent:
    fmu: str                                   # absolute path of the FMU file
    parameters: dict[str, float] = field(default_factory=dict)
    outside: str = ""      # the source, if it leaves the archive or the .ssd's folder:
    #                        used only where the problem file names the FMU itself


def _inside(folder: Path, source: str) -> Path | None:
    """The file ``source`` names relative to ``folder``, or None if it leaves the folder
    (an absolute path, or ``..`` out of it, symbolic links followed)."""
    if Path(source).is_absolute() or "\\" in source:
        return None
    base = folder.resolve()
    target = (folder / source).resolve()
    return target if base in target.parents else None


@dataclass
class SspSystem:
    name: str
    components: dict[str, SspComponent]
    connections: list[tuple]      # ((comp, out), (comp, in), factor, offset)
    aliases: dict[str, list[str]]  # "SYSTEM.connector" -> the component variables behind it


def _q(tag: str) -> str:
    prefix, local = tag.split(":")
    return f"{{{NS[prefix]}}}{local}"


def _local(el) -> str:
    return el.tag.split("}", 1)[-1]


def _parse(data: bytes, label: str, schema: str):
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree
    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as e:
        raise ProblemError(f"{label}: not well-formed XML: {e}") from None
    try:
        validate_tree(root, schema)
    except Exception as e:
        lines = str(e).splitlines()
        raise ProblemError(f"{label}: not a valid SSP 1.0 file: "
                           + "; ".join(x.strip() for x in lines[1:4])) from None
    return root


_READ: dict[tuple[str, float], SspSystem] = {}


def read_ssp(path: Path) -> SspSystem:
    """The plant system an ``.ssp`` or ``.ssd`` file describes (module docstring), read
    and extracted once per process and file version (a validation reads it per sample)."""
    path = Path(path)
    if not path.is_file():
        raise ProblemError(f"plant.ssp: SSP file '{path}' not found")
    key = (str(path.resolve()), path.stat().st_mtime)
    if key not in _READ:
        _READ[key] = _read_ssp(path)
    return _READ[key]


def _read_ssp(path: Path) -> SspSystem:
    """An SSP archive or .ssd file read into the system it describes (its components,
    connections, parameter bindings and units), every element checked as it is met.

    Long, and kept whole: one walk over the SSD's XML in document order, each element's
    checks naming the path of elements above it."""
    from rbrc_cosim.cosim.binding import _extract_root
    if zipfile.is_zipfile(path):
        folder = Path(tempfile.mkdtemp(prefix=f"{path.stem[:40]}-ssp-", dir=_extract_root()))
        infos = check_archive(path, "SSP archive")
        if "SystemStructure.ssd" not in {i.filename for i in infos}:
            raise ProblemError(f"'{path}': an .ssp archive must hold "
                               "SystemStructure.ssd at its root")
        extract(path, folder, "SSP archive", infos)
        ssd = folder / "SystemStructure.ssd"
    else:
        folder, ssd = path.parent, path
    label = str(path)
    root = _parse(ssd.read_bytes(), label, "SystemStructureDescription.xsd")
    system = root.find("ssd:System", NS)
    sname = system.get("name")
    for el in system.find("ssd:Elements", NS) if system.find("ssd:Elements", NS) is not None \
            else ():
        kind = _local(el)
        if kind != "Component":
            raise ProblemError(f"{label}: element '{el.get('name')}' is a {kind}; only "
                               "components (FMUs) directly in the top-level system are "
                               "supported (no nested systems or signal dictionaries)")
    for tag in ("ssd:SignalDictionaries", "ssd:ParameterBindings"):
        if system.find(tag, NS) is not None:
            raise ProblemError(f"{label}: the system's {tag.split(':')[1]} are not "
                               "supported (bind parameters to the components)")
    components: dict[str, SspComponent] = {}
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        name = c.get("name")
        where = f"{label}: component '{name}'"
        ctype = c.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise ProblemError(f"{where} is of type '{ctype}'; only FMUs ({FMU_TYPE}) are "
                               "supported")
        if c.get("implementation", "any") not in ("any", "CoSimulation"):
            raise ProblemError(f"{where} asks for implementation "
                               f"'{c.get('implementation')}'; only CoSimulation is supported")
        for conn in c.findall("ssd:Connectors/ssd:Connector", NS):
            _check_connector(conn, where)
        source = c.get("source") or ""
        fmu = _inside(folder, source)
        if fmu is None:
            components[name] = SspComponent("", _bindings(c, folder, where), source)
            continue
        if not fmu.is_file():
            raise ProblemError(f"{where}: its FMU '{source}' is not in the file (looked "
                               f"at {fmu})")
        components[name] = SspComponent(str(fmu), _bindings(c, folder, where))
    sys_conns = {conn.get("name"): conn.get("kind")
                 for conn in system.findall("ssd:Connectors/ssd:Connector", NS)}
    for conn in system.findall("ssd:Connectors/ssd:Connector", NS):
        _check_connector(conn, f"{label}: system '{sname}'")
    connections, aliases = [], {}
    for cn in system.findall("ssd:Connections/ssd:Connection", NS):
        se, sc = cn.get("startElement"), cn.get("startConnector")
        ee, ec = cn.get("endElement"), cn.get("endConnector")
        where = f"{label}: connection {se or sname}.{sc} -> {ee or sname}.{ec}"
        factor, offset = 1.0, 0.0
        for t in cn:
            kind = _local(t)
            if kind == "LinearTransformation":
                factor = _number(t.get("factor", "1"), f"{where}: LinearTransformation "
                                 "factor")
                offset = _number(t.get("offset", "0"), f"{where}: LinearTransformation "
                                 "offset")
            elif kind not in ("ConnectionGeometry", "Annotations"):
                raise ProblemError(f"{where}: a {kind} is not supported (only "
                                   "LinearTransformation)")
        for e, c in ((se, sc), (ee, ec)):
            if e is not None and e not in components:
                raise ProblemError(f"{where}: no component '{e}'")
            if e is None and c not in sys_conns:
                raise ProblemError(f"{where}: the system has no connector '{c}'")
        if se is None and ee is None:
            raise ProblemError(f"{where}: a connection between two of the system's own "
                               "connectors is not supported")
        if se is None:        # the system's input, fed into a component
            aliases.setdefault(f"{sname}.{sc}", []).append(f"{ee}.{ec}")
            if (factor, offset) != (1.0, 0.0):
                raise ProblemError(f"{where}: a transformation on a system connector is not "
                               "supported")
        elif ee is None:      # a component's output, shown by the system
            aliases.setdefault(f"{sname}.{ec}", []).append(f"{se}.{sc}")
            if (factor, offset) != (1.0, 0.0):
                raise ProblemError(f"{where}: a transformation on a system connector is not "
                                   "supported")
        else:
            connections.append(((se, sc), (ee, ec), factor, offset))
    for k, v in aliases.items():
        if sys_conns.get(k.split(".", 1)[1]) == "output" and len(v) > 1:
            raise ProblemError(f"{label}: the system's output '{k}' is fed by {v}")
    return SspSystem(sname, components, connections, aliases)


def _number(text, what: str) -> float:
    """A finite number from an attribute (the schema admits NaN and INF as xs:double)."""
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise ProblemError(f"{what} is '{text}', not a number") from None
    if not math.isfinite(x):
        raise ProblemError(f"{what} is {text}: it must be a finite number")
    return x


def _check_connector(conn, where: str) -> None:
    kinds = [_local(t) for t in conn if _local(t) in ("Real", "Integer", "Boolean", "String",
                                                       "Enumeration", "Binary")]
    if kinds and kinds[0] != "Real":
        raise ProblemError(f"{where}: connector '{conn.get('name')}' is of type {kinds[0]}; "
                           "only Real connectors are supported")


def _bindings(c, folder: Path, where: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if b.get("type", PARAMETER_SET) != PARAMETER_SET:
            raise ProblemError(f"{where}: a parameter binding of type '{b.get('type')}' is "
                               f"not supported ({PARAMETER_SET} only)")
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise ProblemError(f"{where}: parameter mappings (.ssm) are not supported; name "
                               "the FMU's own parameters in the parameter set")
        prefix = b.get("prefix", "")
        if b.get("source"):
            f = _inside(folder, b.get("source"))
            if f is None:
                raise ProblemError(f"{where}: its parameter file '{b.get('source')}' is "
                                   "outside the SSP file's folder; an SSP file's "
                                   "resources must be inside it (set the parameters in "
                                   "the problem file's [plant.components] instead)")
            if not f.is_file():
                raise ProblemError(f"{where}: its parameter file '{b.get('source')}' is not "
                                   f"in the file (looked at {f})")
            pset = _parse(f.read_bytes(), f"{where}: {b.get('source')}",
                          "SystemStructureParameterValues.xsd")
        else:
            values = b.find("ssd:ParameterValues", NS)
            pset = values.find("ssv:ParameterSet", NS) if values is not None else None
            if pset is None:
                continue
        for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name")
            typed = [t for t in p if _local(t) not in ("Annotations",)]
            if not typed or _local(typed[0]) not in ("Real", "Integer"):
                kind = _local(typed[0]) if typed else "nothing"
                raise ProblemError(f"{where}: parameter '{name}' is of type {kind}; only "
                                   "Real (and Integer) values are supported")
            if prefix:
                if not name.startswith(prefix):
                    continue
                name = name[len(prefix):]
            out[name] = _number(typed[0].get("value"), f"{where}: parameter '{name}'")
    return out
