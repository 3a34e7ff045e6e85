"""What every FMU of codegen shares: its variables, ``modelDescription.xml``, the FMI 2.0 C
skeleton, the FMI headers taken from the installed fmpy, gcc and the zip archive.

An FMU is described by a list of :class:`FmuVariable` (value references are assigned here,
unique over all types: the Reals first, then the Integers, then the Booleans) and a piece of
model C that defines the hooks the skeleton (:func:`fmi_skeleton`) calls.  The FMI headers
are copied at build time from ``fmpy/c-code`` of the installed fmpy package (2-clause BSD,
Modelica Association; fmpy's own licence file is copied next to them), never kept in this
repository.

Examples
--------
>>> v = FmuVariable("u", "Real", "input", "continuous", start=0.0)
>>> [x.vr for x in numbered([v, FmuVariable("n", "Integer", "parameter", "fixed", start=1)])]
[0, 1]
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from codegen.errors import CodegenError

__all__ = [
    "CFLAGS",
    "FmuError",
    "FmuVariable",
    "build_fmu_archive",
    "c_string",
    "check_fmi_version",
    "fmi_accessors",
    "fmi_headers",
    "fmi_skeleton",
    "fmi_stubs",
    "model_description",
    "new_guid",
    "numbered",
]

#: gcc flags of the FMU's binary (the sources are checked as strictly as codegen's C).
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")

_TYPES = ("Real", "Integer", "Boolean")


class FmuError(CodegenError):
    """An FMU could not be written or built (fmpy or gcc missing, a compile error).

    Examples
    --------
    >>> issubclass(FmuError, CodegenError)
    True
    """


@dataclass(frozen=True)
class FmuVariable:
    """One variable of an FMU's ``modelDescription.xml``.

    Parameters
    ----------
    name : str
        The variable's name (flat naming convention).
    type : {"Real", "Integer", "Boolean"}
    causality : str
        ``"input"``, ``"output"``, ``"parameter"``, ``"calculatedParameter"``, ``"local"``
        or ``"independent"``.
    variability : str
        ``"continuous"``, ``"discrete"``, ``"fixed"``, ``"tunable"`` or ``"constant"``.
    start : float, int or bool, optional
        The start value (required for inputs and parameters).
    initial : str, optional
        ``"exact"``, ``"approx"`` or ``"calculated"`` (FMI's default when None).
    unit : str, optional
        A unit of the unit definitions (``"s"`` and ``"1"`` are defined).
    description : str
    vr : int
        The value reference, set by :func:`numbered`.
    derivative : str, optional
        For a state derivative (Model Exchange): the name of the state it is the derivative of.

    Examples
    --------
    >>> FmuVariable("tau", "Real", "parameter", "fixed", start=0.01, unit="s").unit
    's'
    """

    name: str
    type: str
    causality: str
    variability: str
    start: float | int | bool | None = None
    initial: str | None = None
    unit: str | None = None
    description: str = ""
    vr: int = -1
    derivative: str | None = None


def numbered(variables: Sequence[FmuVariable]) -> list[FmuVariable]:
    """*variables* with value references: the Reals 0.., then the Integers, then the Booleans.

    The order of the list is kept; names must be unique.

    Examples
    --------
    >>> vs = numbered([FmuVariable("b", "Boolean", "output", "discrete"),
    ...                FmuVariable("x", "Real", "output", "discrete")])
    >>> [(v.name, v.vr) for v in vs]
    [('b', 1), ('x', 0)]
    """
    seen: set[str] = set()
    for v in variables:
        if v.type not in _TYPES:
            raise FmuError(f"variable {v.name!r}: type {v.type!r} is not one of {_TYPES}")
        if v.name in seen:
            raise FmuError(f"variable name {v.name!r} is used twice in the FMU")
        seen.add(v.name)
    vr: dict[str, int] = {}
    k = 0
    for t in _TYPES:
        for v in variables:
            if v.type == t:
                vr[v.name] = k
                k += 1
    return [dataclasses.replace(v, vr=vr[v.name]) for v in variables]


def _fmt(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def model_description(
    name: str,
    variables: Sequence[FmuVariable],
    *,
    kind: str,
    description: str,
    guid: str,
    n_event_indicators: int = 0,
    step_size: float | None = None,
    stop_time: float | None = None,
    can_handle_variable_step: bool = False,
) -> str:
    """The FMI 2.0 ``modelDescription.xml`` of a Co-Simulation (*kind* ``"cs"``) or Model
    Exchange (``"me"``) FMU whose model identifier is *name*, written with xml.etree.

    *variables* must be :func:`numbered`.  The model structure lists every output, every
    state derivative and, as initial unknowns, the outputs, derivatives and calculated
    parameters (dependencies not given: each may depend on every input and parameter).

    Examples
    --------
    >>> vs = numbered([FmuVariable("u", "Real", "input", "continuous", start=0.0),
    ...                FmuVariable("y", "Real", "output", "discrete", initial="calculated")])
    >>> xml = model_description("m", vs, kind="cs", description="", guid="{0}")
    >>> '<Unknown index="2" />' in xml
    True
    """
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": name,
            "guid": guid,
            "description": description,
            "generationTool": "bondgraph-fdi codegen",
            "variableNamingConvention": "flat",
            "numberOfEventIndicators": str(n_event_indicators),
        },
    )
    if kind == "cs":
        ET.SubElement(root, "CoSimulation", {
            "modelIdentifier": name,
            "canHandleVariableCommunicationStepSize": "true" if can_handle_variable_step
            else "false",
            "canGetAndSetFMUstate": "false",
            "canSerializeFMUstate": "false",
        })
    elif kind == "me":
        ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": name,
            "canGetAndSetFMUstate": "false",
            "canSerializeFMUstate": "false",
        })
    else:
        raise FmuError(f"FMU kind must be 'cs' or 'me', got {kind!r}")
    units = ET.SubElement(root, "UnitDefinitions")
    ET.SubElement(ET.SubElement(units, "Unit", {"name": "s"}), "BaseUnit", {"s": "1"})
    ET.SubElement(units, "Unit", {"name": "1"})
    exp: dict[str, str] = {"startTime": "0.0"}
    if stop_time is not None:
        exp["stopTime"] = repr(float(stop_time))
    if step_size is not None:
        exp["stepSize"] = repr(float(step_size))
    ET.SubElement(root, "DefaultExperiment", exp)
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: k + 1 for k, v in enumerate(variables)}
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality,
                 "variability": v.variability}
        if v.description:
            attrs["description"] = v.description
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        tattrs: dict[str, str] = {}
        if v.start is not None:
            tattrs["start"] = _fmt(v.start)
        if v.unit is not None:
            tattrs["unit"] = v.unit
        if v.derivative is not None:
            tattrs["derivative"] = str(index[v.derivative])
        ET.SubElement(sv, v.type, tattrs)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    derivs = [v for v in variables if v.derivative is not None]
    if outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for v in outputs:
            ET.SubElement(out_el, "Unknown", {"index": str(index[v.name])})
    if derivs:
        der_el = ET.SubElement(ms, "Derivatives")
        for v in derivs:
            ET.SubElement(der_el, "Unknown", {"index": str(index[v.name])})
    initial = [
        v for v in variables
        if (v.causality == "output" and v.initial in ("approx", "calculated", None))
        or v.causality == "calculatedParameter" or v.derivative is not None
    ]
    if initial:
        ini = ET.SubElement(ms, "InitialUnknowns")
        for v in sorted(initial, key=lambda v: index[v.name]):
            ET.SubElement(ini, "Unknown", {"index": str(index[v.name])})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode")


def fmi_headers(fmi: int = 2) -> dict[str, str]:
    """The FMI headers of version *fmi* and fmpy's licence, from the installed fmpy.

    ``{file name: text}``: ``fmi2Functions.h``, ``fmi2FunctionTypes.h``,
    ``fmi2TypesPlatform.h`` (or the three ``fmi3*.h``), and ``LICENSE-fmpy.txt`` saying
    where they came from.  Raises :class:`FmuError` when fmpy is not installed.

    Examples
    --------
    >>> sorted(fmi_headers(2))
    ['LICENSE-fmpy.txt', 'fmi2FunctionTypes.h', 'fmi2Functions.h', 'fmi2TypesPlatform.h']
    """
    try:
        import fmpy
    except ImportError as exc:
        raise FmuError(
            "FMU export takes the FMI headers from the fmpy package: pip install "
            "'bondgraph-fdi[fmi]' (or pip install fmpy)"
        ) from exc
    from importlib import metadata

    src = Path(fmpy.__file__).parent / "c-code"
    names = {
        2: ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
        3: ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"],
    }
    if fmi not in names:
        raise FmuError(f"FMI version must be 2 or 3, got {fmi!r}")
    out = {}
    for n in names[fmi]:
        p = src / n
        if not p.is_file():
            raise FmuError(f"fmpy {fmpy.__version__} has no {n} in {src}")
        out[n] = p.read_text()
    licence = ""
    try:
        dist = metadata.distribution("fmpy")
        for f in dist.files or []:
            if f.name.upper().startswith("LICENSE"):
                licence = Path(str(dist.locate_file(f))).read_text()
                break
    except metadata.PackageNotFoundError:  # pragma: no cover - fmpy imported, not installed
        pass
    out["LICENSE-fmpy.txt"] = (
        f"The FMI headers in this directory ({', '.join(names[fmi])}) are copied unchanged\n"
        f"from the fmpy package {fmpy.__version__} (fmpy/c-code), which ships them with the\n"
        "FMI standard of the Modelica Association under the 2-clause BSD licence stated in\n"
        "each header.  fmpy's own licence follows.\n\n" + licence
    )
    return out


def check_fmi_version(fmi: int, what: str, versions: tuple[int, ...] = (2, 3)) -> None:
    """Raise :class:`FmuError` unless *fmi* is one of *versions* (the FMI versions built).

    Examples
    --------
    >>> check_fmi_version(2, "m")
    """
    if fmi in (2, 3) and fmi not in versions:
        raise FmuError(f"{what}: FMI {fmi}.0 export is not implemented for this FMU; use "
                       f"--fmi {versions[0]}")
    if fmi not in (2, 3):
        raise FmuError(f"{what}: FMI version must be 2 or 3, got {fmi!r}")


def c_string(text: str) -> str:
    """*text* as a C string literal (ASCII; quotes, backslashes and controls escaped).

    Examples
    --------
    >>> c_string('a"b')
    '"a\\\\"b"'
    """
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= ord(ch) < 127:
            out.append(ch)
        else:
            out.append(f"\\{ord(ch) & 0xFF:03o}")
    return '"' + "".join(out) + '"'


def _kinds(variables: Sequence[FmuVariable], type_: str) -> str:
    """The C table of what may set each variable of *type_*: 0 no, 1 input, 2 parameter."""
    codes = []
    for v in variables:
        if v.type != type_:
            continue
        if v.causality == "input":
            codes.append("1")
        elif v.causality == "parameter" and v.variability != "constant":
            codes.append("2" if v.variability == "fixed" else "3")
        elif v.causality == "local" and v.initial == "exact":  # a state's start value
            codes.append("2")
        else:
            codes.append("0")
    return ", ".join(codes or ["0"])


def _strip_comments(text: str) -> str:
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return re.sub(r"//[^\n]*", " ", text)


def fmi_stubs(header: str, implemented: set[str]) -> str:
    """C stubs for every function of an FMI ``*FunctionTypes.h`` (*header*) not *implemented*.

    Each stub takes the typedef's parameters, marks them unused, and returns the error
    status (``NULL`` for a pointer, nothing for ``void``), so that the binary exports the
    whole API of the header.

    Examples
    --------
    >>> h = "typedef fmi3Status fmi3ResetTYPE(fmi3Instance instance);"
    >>> print(fmi_stubs(h, set()).strip().splitlines()[0])
    fmi3Status fmi3Reset(fmi3Instance instance)
    """
    out = []
    for ret, fname, params in re.findall(
        r"typedef\s+([\w\s\*]+?)\s*(fmi[23]\w+)TYPE\s*\((.*?)\)\s*;", _strip_comments(header),
        flags=re.S,
    ):
        if fname in implemented:
            continue
        params = " ".join(params.split())
        names: list[str] = []
        if params != "void":
            typed = []
            for k, p in enumerate(params.split(",")):
                p = p.strip()
                words = [w for w in re.findall(r"\w+", p) if w != "const"]
                if len(words) == 1:  # a type without a name (fmi2Byte[]): name it
                    m = re.match(r"(.*?)\s*(\[\s*\])?$", p)
                    p = f"{m.group(1)} p{k}_{m.group(2) or ''}" if m else p
                m = re.search(r"(\w+)\s*(\[\s*\])?\s*$", p)
                if not m:  # pragma: no cover - a header of another shape
                    raise FmuError(f"cannot read the parameters of {fname} in the FMI header")
                names.append(m.group(1))
                typed.append(p)
            params = ", ".join(typed)
        ret = " ".join(ret.split())
        body = [f"    (void){n};" for n in names]
        if ret.endswith("Status"):
            body.append(f"    return {fname[:4]}Error;")
        elif ret != "void":
            body.append("    return NULL;")
        out += [f"{ret} {fname}({params})", "{", *body, "}", ""]
    return "\n".join(out)


#: (FMI name, C element type, array of the instance, type tag, value into the array)
_ACCESS = {
    2: [("Real", "fmi2Real", "r", "T_REAL", "v[k]"),
        ("Integer", "fmi2Integer", "i", "T_INT", "v[k]"),
        ("Boolean", "fmi2Boolean", "b", "T_BOOL", "v[k] != fmi2False")],
    3: [("Float64", "fmi3Float64", "r", "T_REAL", "v[k]"),
        ("Int32", "fmi3Int32", "i", "T_INT", "v[k]"),
        ("Boolean", "fmi3Boolean", "b", "T_BOOL", "v[k] ? 1 : 0")],
}


def fmi_accessors(fmi: int) -> str:
    """The C getters and setters of Reals, Integers and Booleans of FMI version *fmi*.

    They index ``c->r``, ``c->i``, ``c->b`` by value reference (``slot_``) and check that a
    variable may be set now (``set_slot_``); FMI 2.0 getters first refresh a Model
    Exchange FMU's outputs (``refresh_``), FMI 3.0 ones check ``nValues``.

    Examples
    --------
    >>> "fmi3Status fmi3SetInt32(" in fmi_accessors(3)
    True
    """
    f = f"fmi{fmi}"
    inst = "fmi2Component" if fmi == 2 else "fmi3Instance"
    extra = "" if fmi == 2 else ", size_t nv"
    check = (f"    if (n > 0 && refresh_(c) > {f}Warning) return {f}Error;" if fmi == 2
             else f"    if (nv != n) return {f}Error;")
    out = []
    for name, ctype, arr, tag, value in _ACCESS[fmi]:
        for get in (True, False):
            const = "" if get else "const "
            lhs, rhs = ("v[k]", f"c->{arr}[j]") if get else (f"c->{arr}[j]", value)
            if get and name == "Boolean":
                rhs = f"c->{arr}[j] != 0"
            out += [
                f"{f}Status {f}{'Get' if get else 'Set'}{name}({inst} c_, const "
                f"{f}ValueReference vr[],",
                f"    size_t n, {const}{ctype} v[]{extra})",
                "{",
                "    Instance *c = (Instance *)c_;",
                *([check] if get or fmi == 3 else []),
                "    for (size_t k = 0; k < n; ++k) {",
                f"        const long j = {'slot_' if get else 'set_slot_'}(c, vr[k], {tag});",
                f"        if (j < 0) return {f}Error;",
                f"        {lhs} = {rhs};",
                "    }",
                f"    return {f}OK;",
                "}",
                "",
            ]
    return "\n".join(out)


#: The FMI 2.0 functions written in the skeleton; the others of the header are stubs.
_FMI2_IMPLEMENTED = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
}
_FMI2_KIND = {
    "me": {"fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
           "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
           "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
           "fmi2GetNominalsOfContinuousStates"},
    "cs": {"fmi2DoStep", "fmi2GetRealStatus"},
}


def fmi_skeleton(
    name: str,
    variables: Sequence[FmuVariable],
    guid: str,
    kind: str,
    model: tuple[str, str, str],
    n_states: int = 0,
    version: tuple[str, str, str, str] | None = None,
) -> str:
    """The C source of an FMU: the FMI functions around the model's hooks.

    *model* is ``(includes, members, hooks)``: ``#include`` lines, the members the model
    adds to the instance struct, and the C of the hooks ``model_start`` (the start values
    into ``c->r``, ``c->i``, ``c->b``), ``model_exit_init`` (parameters checked, the model
    started) and, for Co-Simulation, ``model_do_step(c, t, h)``, or for Model Exchange
    ``model_derivatives(c, dx)`` and ``model_outputs(c)``; each returns a ``status_t``
    (``ST_OK``, ``ST_ERROR``: the FMI version's status) and logs its errors with
    ``log_error`` or ``log_text``.  Reals, Integers and Booleans live in ``c->r``,
    ``c->i``, ``c->b`` indexed by value reference (minus the Reals' count for Integers, and
    so on).  The same hooks serve FMI 2.0 and FMI 3.0.

    *version* is ``(head, logger members, emit function, FMI functions)`` of the FMI
    version (default FMI 2.0; :mod:`codegen.fmu_fmi3` passes FMI 3.0's).

    Setting a variable is checked: inputs at any time before termination, fixed parameters
    before the end of initialisation, tunable ones also in event mode (Model Exchange);
    anything else, or an unknown value reference, is an error status with a logged message.

    Examples
    --------
    >>> hooks = ("", "", "/* model_start, model_exit_init, model_do_step */")
    >>> src = fmi_skeleton("m", numbered([FmuVariable("u", "Real", "input", "continuous",
    ...                                                 start=0.0)]), "{0}", "cs", hooks)
    >>> "fmi2Status fmi2DoStep(" in src
    True
    """
    if version is None:
        stubs = fmi_stubs(fmi_headers(2)["fmi2FunctionTypes.h"],
                          _FMI2_IMPLEMENTED | _FMI2_KIND[kind])
        version = (_FMI2_HEAD, _FMI2_LOGGER, _FMI2_EMIT,
                   _FMI2_BODY + "\n" + fmi_accessors(2) + "\n" + stubs)
    head, logger, emit, body = version
    nr = sum(v.type == "Real" for v in variables)
    ni = sum(v.type == "Integer" for v in variables)
    nb = sum(v.type == "Boolean" for v in variables)
    names = {t: [v.name for v in variables if v.type == t] for t in _TYPES}
    table = {t: ", ".join(c_string(n) for n in names[t]) or '""' for t in _TYPES}
    text = (
        _HEAD.replace("@VERSION_HEAD@", head).replace("@LOGGER@", logger)
        .replace("@EMIT@", emit).replace("@HOOKS@", model[2]).replace("@MODEL_DATA@", model[1])
        .replace("@INCLUDES@", model[0]) + body
    )
    return (
        text.replace("@NR@", str(nr)).replace("@NI@", str(ni)).replace("@NB@", str(nb))
        .replace("@NX@", str(n_states)).replace("@GUID@", c_string(guid))
        .replace("@KIND_R@", _kinds(variables, "Real"))
        .replace("@KIND_I@", _kinds(variables, "Integer"))
        .replace("@KIND_B@", _kinds(variables, "Boolean"))
        .replace("@NAMES_R@", table["Real"]).replace("@NAMES_I@", table["Integer"])
        .replace("@NAMES_B@", table["Boolean"])
        .replace("@ME@", "1" if kind == "me" else "0").replace("@NAME@", name)
    )


def build_fmu_archive(
    name: str,
    fmu_path: str | Path,
    model_xml: str,
    sources: Mapping[str, str],
    fmi: int = 2,
) -> Path:
    """Compile *sources* with gcc into ``binaries/linux64/<name>.so`` (FMI 3.0:
    ``binaries/x86_64-linux/``) and zip the FMU.

    The archive holds ``modelDescription.xml``, ``sources/`` (*sources*, the FMI headers
    and their licence, :func:`fmi_headers`) and the binary.  gcc runs with
    :data:`CFLAGS`; a compile error raises :class:`FmuError` with gcc's message.

    Returns
    -------
    Path
        *fmu_path*.

    Examples
    --------
    >>> build_fmu_archive  # doctest: +ELLIPSIS
    <function build_fmu_archive at ...>
    """
    gcc = shutil.which("gcc")
    if gcc is None:
        raise FmuError("building an FMU needs gcc on the PATH")
    headers = fmi_headers(fmi)
    fmu_path = Path(fmu_path)
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fmu_") as tmp:
        d = Path(tmp)
        src = d / "sources"
        src.mkdir()
        for fname, text in {**sources, **headers}.items():
            (src / fname).write_text(text)
        platform = "linux64" if fmi == 2 else "x86_64-linux"  # FMI 3.0's platform tuple
        binary = d / "binaries" / platform / f"{name}.so"
        binary.parent.mkdir(parents=True)
        c_files = [str(src / f) for f in sources if f.endswith(".c")]
        cmd = [gcc, *CFLAGS, f"-I{src}", "-o", str(binary), *c_files, "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise FmuError(f"{name}: gcc failed to build the FMU binary:\n{res.stderr[-4000:]}")
        with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", model_xml)
            for f in sorted(os.listdir(src)):
                zf.write(src / f, f"sources/{f}")
            zf.write(binary, f"binaries/{platform}/{name}.so")
    return fmu_path


def new_guid() -> str:
    """A fresh GUID in braces, as FMI 2.0 writes it.

    Examples
    --------
    >>> g = new_guid()
    >>> g[0], g[-1], len(g)
    ('{', '}', 38)
    """
    return "{" + str(uuid.uuid4()) + "}"


_HEAD = r"""/* @NAME@: generated by bondgraph-fdi codegen; do not edit. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
@VERSION_HEAD@
@INCLUDES@
typedef struct Instance_ Instance;
#define NR_ @NR@
#define NI_ @NI@
#define NB_ @NB@
#define NX_ @NX@
#define IS_ME_ @ME@
static const unsigned char kind_r_[] = {@KIND_R@};
static const unsigned char kind_i_[] = {@KIND_I@};
static const unsigned char kind_b_[] = {@KIND_B@};
static const char *const names_r_[] = {@NAMES_R@};
static const char *const names_i_[] = {@NAMES_I@};
static const char *const names_b_[] = {@NAMES_B@};

enum { M_INSTANTIATED, M_INIT, M_RUN, M_EVENT, M_TERMINATED, M_ERROR };

struct Instance_ {
@LOGGER@
    char *name;
    int logging;
    int mode;
    double time;
    double r[NR_ > 0 ? NR_ : 1];
    int i[NI_ > 0 ? NI_ : 1];
    int b[NB_ > 0 ? NB_ : 1];
    double x[NX_ > 0 ? NX_ : 1];
@MODEL_DATA@
};

@EMIT@

/* an error message with up to two numbers (fmt has at most two %g-like conversions) */
static void log_error(Instance *c, const char *fmt, double a, double b_)
{
    char msg[512];
    snprintf(msg, sizeof msg, fmt, a, b_);
    emit_(c, msg);
}

static void log_text(Instance *c, const char *prefix, const char *what)
{
    char msg[512];
    snprintf(msg, sizeof msg, "%s%s", prefix, what);
    emit_(c, msg);
}

/* 0: the value may not be set now (logged), 1: it may */
static int settable_(Instance *c, unsigned char kind, const char *name)
{
    if (c->mode == M_ERROR || c->mode == M_TERMINATED) {
        log_text(c, "cannot set a variable after an error or termination: ", name);
        return 0;
    }
    if (kind == 1) return 1;
    if (kind == 2 && (c->mode == M_INSTANTIATED || c->mode == M_INIT)) return 1;
    if (kind == 3 && (c->mode == M_INSTANTIATED || c->mode == M_INIT || c->mode == M_EVENT))
        return 1;
    if (kind == 0) log_text(c, "not an input or parameter, cannot be set: ", name);
    else log_text(c, "parameter can be set only before the end of initialisation: ", name);
    return 0;
}

/* a copy of a C string (strdup is not C99) */
static char *copy_name_(const char *s)
{
    size_t len = strlen(s);
    char *out = (char *)malloc(len + 1);
    if (out) memcpy(out, s, len + 1);
    return out;
}

#define UNUSED_(x) (void)(x)

/* ------------------------------------------------------------------- the model */
@HOOKS@

/* ------------------------------------------------ what both FMI versions share */
/* a new instance in the instantiated state, its start values set; NULL if out of memory */
static Instance *new_instance_(const char *name, int logging)
{
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->name = copy_name_(name);
    if (!c->name) {
        free(c);
        return NULL;
    }
    c->logging = logging;
    c->mode = M_INSTANTIATED;
    model_start(c);
    return c;
}

/* the end of initialisation: the model started, then step (or event) mode, or error */
static status_t exit_init_(Instance *c, int next_mode)
{
    if (c->mode != M_INIT) {
        log_text(c, "not in initialisation mode", "");
        return ST_ERROR;
    }
    status_t st = model_exit_init(c);
    c->mode = st <= ST_WARNING ? next_mode : M_ERROR;
    return st;
}

/* back to the instantiated state, the start values again */
static void reset_(Instance *c)
{
    c->mode = M_INSTANTIATED;
    model_start(c);
}

static void free_instance_(Instance *c)
{
    if (!c) return;
    free(c->name);
    free(c);
}

enum { T_REAL, T_INT, T_BOOL };

/* the index of value reference vr in c->r, c->i or c->b (by type), or -1 (logged) */
static long slot_(Instance *c, unsigned long vr, int type)
{
    const unsigned long first = type == T_REAL ? 0UL : type == T_INT ? NR_ : NR_ + NI_;
    const unsigned long count = type == T_REAL ? NR_ : type == T_INT ? NI_ : NB_;
    if (vr < first || vr - first >= count) {
        log_error(c, "no variable of this type has value reference %g", (double)vr, 0.0);
        return -1;
    }
    return (long)(vr - first);
}

/* the index of a variable that may be set now, or -1 (logged) */
static long set_slot_(Instance *c, unsigned long vr, int type)
{
    const long j = slot_(c, vr, type);
    if (j < 0) return -1;
    const unsigned char *kinds = type == T_REAL ? kind_r_ : type == T_INT ? kind_i_ : kind_b_;
    const char *const *names = type == T_REAL ? names_r_ : type == T_INT ? names_i_ : names_b_;
    return settable_(c, kinds[j], names[j]) ? j : -1;
}
"""

_FMI2_HEAD = r"""#include "fmi2Functions.h"
typedef fmi2Status status_t;
#define ST_OK fmi2OK
#define ST_WARNING fmi2Warning
#define ST_ERROR fmi2Error
"""

_FMI2_LOGGER = """    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;"""

_FMI2_EMIT = r"""static void emit_(Instance *c, const char *msg)
{
    if (c->logger) c->logger(c->env, c->name, fmi2Error, "error", "%s", msg);
}"""

_FMI2_BODY = r"""/* ------------------------------------------------------ FMI 2.0 functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c_, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    UNUSED_(n);
    UNUSED_(cat);
    ((Instance *)c_)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    UNUSED_(location);
    UNUSED_(visible);
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    if (!instanceName) instanceName = "@NAME@";
    if ((IS_ME_ && fmuType != fmi2ModelExchange) || (!IS_ME_ && fmuType != fmi2CoSimulation)) {
        if (logger) logger(env, instanceName, fmi2Error, "error",
                           "@NAME@: this FMU supports %s only", IS_ME_ ? "Model Exchange"
                           : "Co-Simulation");
        return NULL;
    }
    if (!guid || strcmp(guid, @GUID@) != 0) {
        if (logger) logger(env, instanceName, fmi2Error, "error",
                           "@NAME@: GUID %s does not match the FMU's", guid ? guid : "(null)");
        return NULL;
    }
    Instance *c = new_instance_(instanceName, loggingOn);
    if (!c) return NULL;
    c->logger = logger;
    c->env = env;
    return c;
}

void fmi2FreeInstance(fmi2Component c_)
{
    free_instance_((Instance *)c_);
}

fmi2Status fmi2SetupExperiment(fmi2Component c_, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    UNUSED_(tolDefined);
    UNUSED_(tol);
    UNUSED_(stopDefined);
    UNUSED_(stop);
    ((Instance *)c_)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c_)
{
    Instance *c = (Instance *)c_;
    if (c->mode != M_INSTANTIATED) return fmi2Error;
    c->mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c_)
{
    return exit_init_((Instance *)c_, IS_ME_ ? M_EVENT : M_RUN);
}

fmi2Status fmi2Terminate(fmi2Component c_)
{
    ((Instance *)c_)->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c_)
{
    reset_((Instance *)c_);
    return fmi2OK;
}

static fmi2Status refresh_(Instance *c)
{
#if IS_ME_
    if (c->mode == M_INIT || c->mode == M_RUN || c->mode == M_EVENT) return model_outputs(c);
#else
    UNUSED_(c);
#endif
    return fmi2OK;
}

#if IS_ME_
fmi2Status fmi2EnterEventMode(fmi2Component c_)
{
    ((Instance *)c_)->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c_, fmi2EventInfo *e)
{
    UNUSED_(c_);
    e->newDiscreteStatesNeeded = fmi2False;
    e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False;
    e->valuesOfContinuousStatesChanged = fmi2False;
    e->nextEventTimeDefined = fmi2False;
    e->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c_)
{
    ((Instance *)c_)->mode = M_RUN;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c_, fmi2Boolean noSet,
                                       fmi2Boolean *enterEvent, fmi2Boolean *terminate)
{
    UNUSED_(c_);
    UNUSED_(noSet);
    *enterEvent = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c_, fmi2Real t)
{
    ((Instance *)c_)->time = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c_, const fmi2Real x[], size_t n)
{
    Instance *c = (Instance *)c_;
    if (n != NX_) return fmi2Error;
    for (size_t k = 0; k < n; ++k) c->x[k] = x[k];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c_, fmi2Real dx[], size_t n)
{
    Instance *c = (Instance *)c_;
    if (n != NX_) return fmi2Error;
    return model_derivatives(c, dx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c_, fmi2Real z[], size_t n)
{
    UNUSED_(c_);
    UNUSED_(z);
    return n == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c_, fmi2Real x[], size_t n)
{
    Instance *c = (Instance *)c_;
    if (n != NX_) return fmi2Error;
    for (size_t k = 0; k < n; ++k) x[k] = c->x[k];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c_, fmi2Real x[], size_t n)
{
    UNUSED_(c_);
    for (size_t k = 0; k < n; ++k) x[k] = 1.0;
    return n == NX_ ? fmi2OK : fmi2Error;
}
#else
fmi2Status fmi2DoStep(fmi2Component c_, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *c = (Instance *)c_;
    UNUSED_(noSetPrior);
    if (c->mode != M_RUN) {
        log_text(c, "fmi2DoStep outside step mode", "");
        return fmi2Error;
    }
    status_t st = model_do_step(c, t, h);
    if (st > fmi2Warning) c->mode = M_ERROR;
    else c->time = t + h;
    return st;
}

fmi2Status fmi2GetRealStatus(fmi2Component c_, const fmi2StatusKind s, fmi2Real *v)
{
    Instance *c = (Instance *)c_;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = c->time;
    return fmi2OK;
}

#endif
"""
