"""What pythonfmu leaves out of an FMU's model description: units, initial unknowns.

FMI 2.0 wants every ``unit`` attribute of a ``<Real>`` declared in a
``<UnitDefinitions>`` element, which the schema puts right after
``<CoSimulation>``, and every output computed at initialisation listed under
``<ModelStructure><InitialUnknowns>``.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element


def add_units(root: Element, units: dict[str, str]) -> Element:
    """Give each named ``<ScalarVariable>``'s ``<Real>`` its unit and declare the units.

    ``units`` maps variable names to unit strings (``"MPa"``, ``"N m s/rad"``);
    names not in the description are ignored, empty units are left out.
    """
    used: list[str] = []
    variables = root.find("ModelVariables")
    for sv in [] if variables is None else variables.findall("ScalarVariable"):
        unit = units.get(sv.get("name", ""), "")
        real = sv.find("Real")
        if unit and real is not None:
            real.set("unit", unit)
            if unit not in used:
                used.append(unit)
    if used:
        defs = Element("UnitDefinitions")
        for unit in used:
            defs.append(Element("Unit", {"name": unit}))
        tags = [child.tag for child in root]
        at = max((i + 1 for i, tag in enumerate(tags)
                  if tag in ("ModelExchange", "CoSimulation")), default=0)
        root.insert(at, defs)
    return root


def add_initial_unknowns(root: Element) -> Element:
    """List every output (``initial`` calculated, FMI 2.0's default) as an initial unknown."""
    variables = root.find("ModelVariables")
    structure = root.find("ModelStructure")
    if variables is None or structure is None:
        return root
    unknowns = Element("InitialUnknowns")
    for i, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        if sv.get("causality") == "output" and sv.get("initial", "calculated") == "calculated":
            unknowns.append(Element("Unknown", {"index": str(i)}))
    if len(unknowns):
        structure.append(unknowns)
    return root


def complete(root: Element, units: dict[str, str]) -> Element:
    """Both of the above."""
    return add_initial_unknowns(add_units(root, units))
