"""FMI 3.0 for the Co-Simulation FMUs of codegen: a second thin layer of FMI functions
around the same model hooks as FMI 2.0 (:func:`codegen.fmu_package.fmi_skeleton`), and the
FMI 3.0 ``modelDescription.xml``.

The functions a Co-Simulation FMU needs are written here (instantiation, initialisation,
``fmi3DoStep``, the Float64, Int32 and Boolean getters and setters); every other function
the FMI 3.0 header declares is generated from the header's own typedefs (copied from the
installed fmpy at build time) as a stub that returns ``fmi3Error`` (``NULL`` for the other
instantiations), so that the binary exports the whole API.  Reals are ``Float64``,
Integers ``Int32``; the first Real (value reference 0) is the independent variable
``time``, which FMI 3.0 requires.

Examples
--------
>>> from codegen.fmu_package import FmuVariable, numbered
>>> vs = numbered([FmuVariable("u", "Real", "input", "continuous", start=0.0)])
>>> '<Float64 name="u"' in model_description3("m", vs, description="", token="{0}")
True
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

from codegen.fmu_package import (
    FmuError,
    FmuVariable,
    fmi_accessors,
    fmi_headers,
    fmi_skeleton,
    fmi_stubs,
)

__all__ = ["fmi3_skeleton", "model_description3"]

_TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def model_description3(
    name: str,
    variables: Sequence[FmuVariable],
    *,
    description: str,
    token: str,
    step_size: float | None = None,
) -> str:
    """The FMI 3.0 ``modelDescription.xml`` of a Co-Simulation FMU (xml.etree).

    *variables* must be numbered (:func:`codegen.fmu_package.numbered`); the model
    structure lists the outputs and, as initial unknowns, the calculated outputs and
    parameters.

    Examples
    --------
    >>> from codegen.fmu_package import FmuVariable, numbered
    >>> vs = numbered([FmuVariable("y", "Real", "output", "discrete", initial="calculated")])
    >>> '<Output valueReference="0" />' in model_description3("m", vs, description="",
    ...                                                      token="{0}")
    True
    """
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": name,
        "instantiationToken": token,
        "description": description,
        "generationTool": "bondgraph-fdi codegen",
        "variableNamingConvention": "flat",
    })
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": name,
        "canHandleVariableCommunicationStepSize": "false",
        "canGetAndSetFMUState": "false",
        "canSerializeFMUState": "false",
        "hasEventMode": "false",
        "providesIntermediateUpdate": "false",
    })
    units = ET.SubElement(root, "UnitDefinitions")
    ET.SubElement(ET.SubElement(units, "Unit", {"name": "s"}), "BaseUnit", {"s": "1"})
    exp = {"startTime": "0.0"}
    if step_size is not None:
        exp["stepSize"] = repr(float(step_size))
    ET.SubElement(root, "DefaultExperiment", exp)
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        if v.derivative is not None:
            raise FmuError(f"{name}: FMI 3.0 export is for Co-Simulation FMUs (no states)")
        attrs = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality,
                 "variability": v.variability}
        if v.description:
            attrs["description"] = v.description
        if v.initial is not None:
            attrs["initial"] = v.initial
        if v.start is not None:
            attrs["start"] = (("true" if v.start else "false") if v.type == "Boolean"
                              else str(int(v.start)) if v.type == "Integer"
                              else repr(float(v.start)))
        if v.unit is not None:
            attrs["unit"] = v.unit
        ET.SubElement(mv, _TYPE3[v.type], attrs)
    ms = ET.SubElement(root, "ModelStructure")
    for v in variables:
        if v.causality == "output":
            ET.SubElement(ms, "Output", {"valueReference": str(v.vr)})
    for v in variables:
        if (v.causality == "output" and v.initial in ("approx", "calculated", None)) or (
            v.causality == "calculatedParameter"
        ):
            ET.SubElement(ms, "InitialUnknown", {"valueReference": str(v.vr)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode")


_IMPLEMENTED = {
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateCoSimulation", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset",
    "fmi3EnterStepMode", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32", "fmi3SetInt32",
    "fmi3GetBoolean", "fmi3SetBoolean", "fmi3DoStep",
}


def fmi3_skeleton(
    name: str, variables: Sequence[FmuVariable], token: str, model: tuple[str, str, str]
) -> str:
    """The C source of an FMI 3.0 Co-Simulation FMU around the model's hooks.

    The hooks are those of :func:`codegen.fmu_package.fmi_skeleton` (Co-Simulation); the
    first of *variables* must be the independent Real ``time``.

    Examples
    --------
    >>> fmi3_skeleton  # doctest: +ELLIPSIS
    <function fmi3_skeleton at ...>
    """
    if not variables or variables[0].causality != "independent" or variables[0].vr != 0:
        raise FmuError(f"{name}: an FMI 3.0 FMU's first variable is the independent time")
    stubs = fmi_stubs(fmi_headers(3)["fmi3FunctionTypes.h"], _IMPLEMENTED)
    body = _FMI3_BODY + "\n" + fmi_accessors(3) + "\n" + stubs
    version = (_FMI3_HEAD, _FMI3_LOGGER, _FMI3_EMIT, body)
    return fmi_skeleton(name, variables, token, "cs", model, version=version)


_FMI3_HEAD = r"""#include "fmi3Functions.h"
typedef fmi3Status status_t;
#define ST_OK fmi3OK
#define ST_WARNING fmi3Warning
#define ST_ERROR fmi3Error
"""

_FMI3_LOGGER = """    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;"""

_FMI3_EMIT = r"""static void emit_(Instance *c, const char *msg)
{
    if (c->logger) c->logger(c->env, fmi3Error, "error", msg);
}"""

_FMI3_BODY = r"""/* ---------------------------------------------------- FMI 3.0 functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c_, fmi3Boolean on, size_t n, const fmi3String cat[])
{
    UNUSED_(n);
    UNUSED_(cat);
    ((Instance *)c_)->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String token,
    fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
    fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    UNUSED_(resourcePath);
    UNUSED_(visible);
    UNUSED_(earlyReturnAllowed);
    UNUSED_(requiredIntermediateVariables);
    UNUSED_(nRequiredIntermediateVariables);
    UNUSED_(intermediateUpdate);
    if (!instanceName) instanceName = "@NAME@";
    if (eventModeUsed) {
        if (logMessage) logMessage(env, fmi3Error, "error", "@NAME@: no event mode");
        return NULL;
    }
    if (!token || strcmp(token, @GUID@) != 0) {
        if (logMessage) logMessage(env, fmi3Error, "error",
                                   "@NAME@: the instantiation token does not match the FMU's");
        return NULL;
    }
    Instance *c = new_instance_(instanceName, loggingOn);
    if (!c) return NULL;
    c->logger = logMessage;
    c->env = env;
    return c;
}

void fmi3FreeInstance(fmi3Instance c_)
{
    free_instance_((Instance *)c_);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c_, fmi3Boolean tolDefined,
                                       fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop)
{
    Instance *c = (Instance *)c_;
    UNUSED_(tolDefined);
    UNUSED_(tol);
    UNUSED_(stopDefined);
    UNUSED_(stop);
    if (c->mode != M_INSTANTIATED) return fmi3Error;
    c->time = c->r[0] = start;
    c->mode = M_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c_)
{
    return exit_init_((Instance *)c_, M_RUN);
}

fmi3Status fmi3EnterStepMode(fmi3Instance c_)
{
    UNUSED_(c_);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c_)
{
    ((Instance *)c_)->mode = M_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c_)
{
    reset_((Instance *)c_);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c_, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Instance *c = (Instance *)c_;
    UNUSED_(noSetFMUStatePriorToCurrentPoint);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (c->mode != M_RUN) {
        log_text(c, "fmi3DoStep outside step mode", "");
        return fmi3Error;
    }
    status_t st = model_do_step(c, t, h);
    if (st > fmi3Warning) c->mode = M_ERROR;
    else c->time = c->r[0] = t + h;
    if (lastSuccessfulTime) *lastSuccessfulTime = c->time;
    return st;
}
"""
