"""Export a scenario as an SSP 1.0 archive (System Structure and Parameterization).

The archive holds ``SystemStructure.ssd`` (one component per instance, the connected variables as
connectors, every parameter the master would apply as an inline parameter set, the connections,
the default experiment) and the FMUs under ``resources/``. Importers choose their own stepping:
libcosim's fixed-step algorithm and FMPy's ``simulate_ssp`` hand every input the value its source
had at the start of the step (Jacobi), while our master steps Gauss-Seidel; ``albedo-cosim run``
does Jacobi too with ``Master(..., stepping="jacobi")``, which is how the exports are checked.
"""

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path


from .master import Master, resolve_fmu
from .scenario import ScenarioError
from .outputs import OutputFile
from .validate import describe_all, input_files, preflight

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def export_ssp(scenario, out, say=print):
    """Write ``scenario`` (loaded) to the SSP archive ``out`` (a path, which must not exist yet,
    or an :class:`~cosim.runtime.outputs.OutputFile`); returns the notes (list of str)."""
    out = out if isinstance(out, OutputFile) else OutputFile(out, option=None,
                                                             inputs=input_files(scenario))
    out.check()
    notes = []
    master = Master(scenario, None, say=notes.append)
    paths = {name: resolve_fmu(scenario, spec.fmu) for name, spec in scenario.instances.items()}
    params = preflight(master, paths)           # every check of a run, before anything is written
    described = describe_all(paths)
    master.instances = described
    connections = master._connections()
    if scenario.tf:
        notes.append(f"not exported: [log] tf {sorted(scenario.tf)} (MCAP frames; SSP has none)")
    for name, values in params.items():
        kinds = {described[name].variables[v].type for v in values}
        unsupported = kinds - {"Real", "Integer", "Boolean", "String"}
        if unsupported:
            raise ScenarioError(f"export-ssp: {name} has parameters of type {sorted(unsupported)}, "
                                "which SSP 1.0 parameter sets cannot carry")
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": scenario.name,
                       "generationTool": "albedo-cosim"})
    system = ET.SubElement(root, _q("ssd", "System"), name=scenario.name)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    connected = _connectors(scenario, connections)
    sources = {}
    for name, path in paths.items():
        source = sources.setdefault(str(path), f"resources/{Path(path).stem}.fmu")
        if list(sources.values()).count(source) > 1:           # two FMUs with one file name
            source = sources[str(path)] = f"resources/{name}_{Path(path).stem}.fmu"
        _component(elements, name, source, connected[name], params[name], described[name])
    links = ET.SubElement(system, _q("ssd", "Connections"))
    for src, src_vars, dst, dst_vars, _ in connections:
        for a, b in zip(src_vars, dst_vars):
            ET.SubElement(links, _q("ssd", "Connection"),
                          {"startElement": src, "startConnector": a, "endElement": dst,
                           "endConnector": b})
    ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                  {"startTime": "0.0", "stopTime": repr(scenario.stop_time)})
    ET.indent(root)
    _write_archive(out, root, sources)
    for line in notes:
        say(line)
    return notes


def _connectors(scenario, connections):
    """{instance: {"input": [names], "output": [names]}}: only connected variables (FMPy's
    simulate_ssp writes 0.0 to every declared input)."""
    connected = {name: {"input": [], "output": []} for name in scenario.instances}
    for src, src_vars, dst, dst_vars, _ in connections:
        for v in src_vars:
            if v not in connected[src]["output"]:
                connected[src]["output"].append(v)
        connected[dst]["input"].extend(v for v in dst_vars if v not in connected[dst]["input"])
    return connected


def _component(elements, name, source, connected, params, described):
    """One ssd:Component with its connectors and an inline parameter set of ``params``."""
    component = ET.SubElement(elements, _q("ssd", "Component"),
                              {"name": name, "source": source,
                               "type": "application/x-fmu-sharedlibrary"})
    connectors = ET.SubElement(component, _q("ssd", "Connectors"))
    for kind in ("input", "output"):
        for v in connected[kind]:
            c = ET.SubElement(connectors, _q("ssd", "Connector"), name=v, kind=kind)
            ET.SubElement(c, _q("ssc", "Real"))
    if not params:
        return
    bindings = ET.SubElement(component, _q("ssd", "ParameterBindings"))
    binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
    values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
    pset = ET.SubElement(values, _q("ssv", "ParameterSet"), version="1.0", name=name)
    plist = ET.SubElement(pset, _q("ssv", "Parameters"))
    for var, value in params.items():
        kind = described.variables[var].type
        p = ET.SubElement(plist, _q("ssv", "Parameter"), name=var)
        text = (("true" if value else "false") if kind == "Boolean"
                else repr(float(value)) if kind == "Real" else str(value))
        ET.SubElement(p, _q("ssv", kind), value=text)


def _write_archive(out, root, sources):
    """The .ssp zip (SystemStructure.ssd and the FMUs) through ``out`` (an OutputFile): written
    under its partial name and renamed over the target when complete."""
    with out:
        out.open()
        with out.file() as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", b'<?xml version="1.0" encoding="UTF-8"?>\n'
                       + ET.tostring(root, encoding="utf-8"))
            for path, source in sources.items():
                z.write(path, source)
        return out.commit()
