"""The variable table of the BeltDrive FMU (declared once; see ``table``).

Defaults are the typical values of docs/belt_drive.md (``belt_drive.DriveParameters``).
Engine speeds are in revolutions per minute (unit "rev/min", BaseUnit rad/s with factor 2 pi/60).
"""

from __future__ import annotations

from .. import __version__
from ..core.belt_drive import DEFAULT_MAX_STEP, DriveParameters
from .table import TABLE_SLAVE_CAPABILITIES, ModelInfo, Variable

_D = DriveParameters()
#: Outputs whose value at a communication point depends directly on the feedback inputs (through
#: the alternator's acceleration), used for ModelStructure/Outputs dependencies.
_FEEDBACK = ("tight_dynamic_tension", "slack_dynamic_tension")


def _real(name, causality, variability, unit, description, **kw) -> Variable:
    return Variable(name, "Real", causality, variability, description, unit=unit, **kw)


def _param(name, unit, description, start=None, **kw) -> Variable:
    start = getattr(_D, name) if start is None else start
    return _real(name, "parameter", "fixed", unit, description, start=start, initial="exact", **kw)


def _positive(name, unit, description, **kw) -> Variable:
    return _param(name, unit, description, minimum=0.0, min_open=True, **kw)


def _output(name, unit, description, feedthrough=()) -> Variable:
    return _real(name, "output", "continuous", unit, description, initial="calculated",
                 output_dependencies=feedthrough)


VARIABLES = (
    # -- inputs ---------------------------------------------------------------------------------
    _real("tight_dynamic_tension", "input", "continuous", "N",
          "Dynamic tension of the tight span from its transverse vibration (the span FMU's "
          "dynamic_tension), held over the step; used only when two_way = 1.", start=0.0),
    _real("slack_dynamic_tension", "input", "continuous", "N",
          "Dynamic tension of the slack span from its transverse vibration, held over the step; "
          "used only when two_way = 1.", start=0.0),
    # -- parameters -----------------------------------------------------------------------------
    _positive("rpm", "rev/min", "Mean engine (crank) speed; Omega_e = 2 pi rpm / 60."),
    _positive("r1", "m", "Crank pulley radius."),
    _positive("r2", "m", "Alternator pulley radius."),
    _positive("I2", "kg.m2", "Inertia of the alternator rotor and pulley."),
    _param("M2", "N.m", "Alternator load torque (negative: motoring)."),
    _param("c_alt", "N.m.s/rad", "Alternator viscous loss (torque c_alt theta2').", minimum=0.0),
    _positive("EA", "N", "Longitudinal stiffness of the belt."),
    _positive("L_t", "m", "Length of the tight span (crank -> alternator); its stiffness is EA/L_t."),
    _positive("L_s", "m", "Length of the slack span (alternator -> crank), in series with the "
              "tensioner: k_s = 1/(L_s/EA + 1/k_tens)."),
    _positive("T_pre", "N", "Installation (pre-)tension of both spans."),
    _positive("k_tens", "N/m", "Stiffness of the spring tensioner on the slack side."),
    _param("beta", "s", "Kelvin damping ratio of the belt: span tension T_pre +/- k (d + beta d').",
           minimum=0.0),
    _positive("order", "1", "Dominant firing order k of the crank speed fluctuation "
              "(2 for an inline four-cylinder four-stroke)."),
    _param("eps_idle", "1", "Relative crank speed fluctuation at idle; at speed rpm it is "
           "eps = eps_idle (rpm_idle/rpm)^2, and theta1' = Omega_e (1 + eps sin(k Omega_e t)).",
           minimum=0.0, maximum=1.0, max_open=True),
    _positive("rpm_idle", "rev/min", "Idle speed."),
    Variable("two_way", "Integer", "parameter", "fixed",
             "Span feedback: 0 one-way (the drive ignores its inputs), 1 two-way (the spans' "
             "dynamic tensions act on the alternator).", start=0, initial="exact",
             minimum=0, maximum=1, choices=((0, "one-way"), (1, "two-way"))),
    _param("max_step", "s", f"Upper bound on the internal RK4 step; 0 = automatic "
           f"({DEFAULT_MAX_STEP:g} s).", start=0.0, minimum=0.0),
    # -- outputs --------------------------------------------------------------------------------
    _output("tight_speed", "m/s", "Transport speed of the tight span: the mean of the pulley "
            "surface speeds (r1 theta1' + r2 theta2')/2."),
    _output("tight_acceleration", "m/s2", "Derivative of tight_speed.", _FEEDBACK),
    _output("tight_tension", "N", "Quasi-static tension of the tight span, "
            "T_pre + (EA/L_t)(d + beta d') (without the span's own dynamic tension)."),
    _output("slack_speed", "m/s", "Transport speed of the slack span (equal to tight_speed in "
            "this model: the belt is inextensible between the pulleys' mean speeds)."),
    _output("slack_acceleration", "m/s2", "Derivative of slack_speed.", _FEEDBACK),
    _output("slack_tension", "N", "Quasi-static tension of the slack span, T_pre - k_s (d + beta d')."),
    _output("stretch", "m", "Belt stretch d = r1 theta1 - r2 theta2 fed into the tight span."),
    _output("crank_speed", "rad/s", "Crank pulley speed theta1' (prescribed)."),
    _output("alternator_speed", "rad/s", "Alternator pulley speed theta2'."),
)

_DOCS = (
    ("Model", """
<p>Rotational dynamics of a two-pulley belt drive with a spring tensioner on the slack side
(the belt-drive scenario of the viscostring repository, docs/belt_drive.md). The crank speed is prescribed with the engine's firing-order
fluctuation; the alternator is an inertia with a load torque; the spans are longitudinal Kelvin
springs:</p>
<pre>theta1'  = Omega_e (1 + eps sin(k Omega_e t)),  Omega_e = 2 pi rpm/60,  eps = eps_idle (rpm_idle/rpm)^2
d        = r1 theta1 - r2 theta2
T_tight  = T_pre + (EA/L_t) (d + beta d')
T_slack  = T_pre - k_s (d + beta d'),   k_s = 1/(L_s/EA + 1/k_tens)
I2 theta2'' = r2 (T_tight + dT_tight - T_slack - dT_slack) - M2 - c_alt theta2'
v        = (r1 theta1' + r2 theta2')/2  (both spans),  a = v'</pre>
<p>dT_tight, dT_slack are the inputs (the spans' dynamic tensions), used when two_way = 1.
The state (d, theta2') starts on the exact periodic steady state of the drive without feedback,
so there is no start-up transient. It is integrated with fixed-step RK4 sub-steps that land on
each communication point. With the defaults the alternator's rotational mode is at
{f_rot:.1f} Hz, met by order {order:g} at {rpm_rot:.0f} rpm.</p>"""),
    ("Errors and statuses", """
<p>Parameters out of range (checked on leaving initialization mode), non-finite inputs, a step
size &lt;= 0 or a step that does not start at the FMU's time make <code>fmi2DoStep</code> return
fmi2Discard with a logged message naming the variable, its value and the allowed range. A span
tension that drops to zero or below (the belt goes slack: near the rotational resonance the
tension swing can exceed the mean tension) is a persistent failure: the taut Kelvin-belt model does
not apply there, the message names the span, the tension and the time, and every later step is
rejected. Log messages are forwarded when the instance is created with loggingOn = true.</p>"""),
)


#: The native build (fmi/native) reports errors with the statuses FMI 2.0 prescribes.
_NATIVE_DOCS = (
    ("Errors and statuses", """
<p>Every call answers with the status FMI 2.0 prescribes, and every failure is logged with a
message naming the variable, its value and the allowed range. A parameter or input value outside
its range (the range column below; NaN and infinities included) makes the setter return
<code>fmi2Error</code>. Combinations the table cannot check make
<code>fmi2ExitInitializationMode</code> return <code>fmi2Error</code>: the crank speed fluctuation
eps = eps_idle (rpm_idle/rpm)^2 must stay below 1, and both span tensions must be positive at the
start. A step size &lt;= 0, a step that does not start at the FMU's time, a non-finite state and
a span tension that drops to zero or below during a step (the belt goes slack: near the rotational
resonance the tension swing can exceed the mean tension; the message names the span, the tension
and the time) make <code>fmi2DoStep</code> return <code>fmi2Error</code>. A call that FMI does not
allow in the instance's current state returns <code>fmi2Error</code> naming the function and the
state.</p>
<p>After <code>fmi2Error</code> the instance is in FMI's error state: it accepts
<code>fmi2Reset</code>, <code>fmi2SetFMUstate</code> (an FMU state saved before the failure),
<code>fmi2FreeInstance</code>, the FMU-state functions, <code>fmi2SetDebugLogging</code> and
reading variables (outputs read NaN); everything else returns <code>fmi2Error</code>.</p>
<p>Error messages always reach the logger; warnings and Discard messages only when logging is on
(loggingOn in fmi2Instantiate, or fmi2SetDebugLogging with the categories logStatusWarning,
logStatusDiscard or logAll). FMU states (fmi2GetFMUstate, fmi2SerializeFMUstate) carry a
magic, the model identifier, the GUID, a layout hash, their length and a checksum: a truncated,
corrupted or foreign state is refused with <code>fmi2Error</code>.</p>"""),
)


def documentation_values(config: dict) -> dict:
    import math
    w = _D.rotational_frequency
    return {"f_rot": w / (2 * math.pi), "order": _D.order, "rpm_rot": w / _D.order * 60 / (2 * math.pi)}


DRIVE_FMU = ModelInfo(
    model_name="BeltDrive",
    description=("Rotational model of a two-pulley belt drive (crank with firing-order speed "
                 "fluctuation, alternator inertia with load torque, Kelvin belt spans, slack-side "
                 "tensioner): outputs speed, acceleration and tension of each span."),
    variables=VARIABLES,
    config={},
    default_experiment={"startTime": 0.0, "stopTime": 0.1, "stepSize": 2e-4},
    capabilities=TABLE_SLAVE_CAPABILITIES,
    documentation=_DOCS,
    documentation_values=documentation_values,
    native_documentation=_NATIVE_DOCS,
    version=__version__,
)
