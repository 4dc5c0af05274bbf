"""The variable table of the ViscoelasticString FMU (declared once; see ``table``).

Defaults reproduce the paper's Fig. 4 case: k1 = 20, k2 = 0.5, k3 = 1000 and f1(0) = 0.01, with
L = 1 m, rho = 7860 kg/m3, E1 = E2 = 3e10 Pa, T0 = 100 N (A and eta2 follow from k1 and k3).
"""

from __future__ import annotations

from .. import __version__
from ..core.integrate import CONVERGENCE_TOLERANCE
from ..core.materials import REGISTRY
from ..core.model import FRAME_REGISTRY, STRAIN_REGISTRY
from ..core.parameters import MAX_MODES, fig4_physical
from ..core.truncation import NOISE_FLOOR
from .table import TABLE_SLAVE_CAPABILITIES, ModelInfo, Variable

#: FMU ``material`` integer -> material registry name (the codes are the registry's).
MATERIAL_KINDS = {k.code: k.name for k in REGISTRY}
#: FMU ``strain`` integer -> StringModel strain (the codes are the strain registry's).
STRAIN_KINDS = {k.code: k.name for k in STRAIN_REGISTRY}
#: FMU ``frame`` integer -> StringModel frame (the codes are the frame registry's).
FRAME_KINDS = {k.code: k.name for k in FRAME_REGISTRY}
#: Default mode count of a build (``build_fmu.py --modes``).
DEFAULT_MODES = 4
#: Initial amplitude of mode 1 in the Fig. 4 case.
FIG4_F1 = 0.01

_FIG4 = fig4_physical()


def _f0_start(i: int) -> float:
    return FIG4_F1 if i == 1 else 0.0


def _real(name, causality, variability, unit, description, **kw) -> Variable:
    return Variable(name, "Real", causality, variability, description, unit=unit, **kw)


def _param(name, unit, start, description, **kw) -> Variable:
    return _real(name, "parameter", "fixed", unit, description, start=start, initial="exact", **kw)


def _output(name, unit, description, depends, **kw) -> Variable:
    return _real(name, "output", "continuous", unit, description, initial="calculated",
                 initial_dependencies=depends, **kw)


VARIABLES = (
    # -- inputs (values at the start of each communication step, docs/model.md section 8) ------------
    _real("speed", "input", "continuous", "m/s",
          "Axial transport speed v_k at the start of the communication step; within the step "
          "v(t) = v_k + a_k (t - t_k). At or above the critical speed sqrt(tension/(rho A)) the "
          "step is still simulated but a warning is logged.", start=0.0),
    _real("acceleration", "input", "continuous", "m/s2",
          "Axial acceleration a_k = dv/dt, held over the communication step (0 gives "
          "piecewise-constant speed without an acceleration term).", start=0.0),
    _real("tension", "input", "continuous", "N",
          "Span tension T_k, held over the communication step.", start=_FIG4.T0,
          minimum=0.0, min_open=True),
    # -- parameters -----------------------------------------------------------------------------
    _param("L", "m", _FIG4.L, "Span length between the two supports.", minimum=0.0, min_open=True),
    _param("rho", "kg/m3", _FIG4.rho, "Density of the string.", minimum=0.0, min_open=True),
    _param("A", "m2", _FIG4.A, "Cross-section area (the default gives k1 = sqrt(E1 A / T0) = 20).",
           minimum=0.0, min_open=True),
    _param("E1", "Pa", _FIG4.E1,
           "Instantaneous (series) spring modulus of the three-parameter solid; the elastic law "
           "uses this modulus.", minimum=0.0, min_open=True),
    _param("E2", "Pa", _FIG4.E2,
           "Spring modulus of the Voigt element (0: fluid-type material that relaxes fully; "
           "the default gives k2 = E1/(E1+E2) = 0.5).", minimum=0.0),
    _param("eta2", "Pa.s", _FIG4.eta2,
           "Dashpot viscosity of the Voigt element (the default gives k3 = (E1+E2) L / (eta2 c2) "
           "= 1000, c2 = sqrt(T0/(rho A))).", minimum=0.0, min_open=True),
    _param("T0", "N", _FIG4.T0,
           "Reference tension: sets the wave speed c2 = sqrt(T0/(rho A)), the nondimensional "
           "time tau = c2 t / L and the nondimensional material.", minimum=0.0, min_open=True),
    Variable("material", "Integer", "parameter", "fixed",
             "Constitutive law: " + "; ".join(f"{k.code} = {k.description}" for k in REGISTRY) + ".",
             start=1, initial="exact", minimum=min(MATERIAL_KINDS), maximum=max(MATERIAL_KINDS),
             choices=tuple((k.code, k.label) for k in REGISTRY)),
    Variable("strain", "Integer", "parameter", "fixed",
             "Strain measure: " + "; ".join(f"{k.code} = {k.description}" for k in STRAIN_REGISTRY) + ".",
             start=0, initial="exact", minimum=min(STRAIN_KINDS), maximum=max(STRAIN_KINDS),
             choices=tuple((k.code, k.label) for k in STRAIN_REGISTRY)),
    Variable("frame", "Integer", "parameter", "fixed",
             "Frame of the hereditary law: "
             + "; ".join(f"{k.code} = {k.description}" for k in FRAME_REGISTRY)
             + " (docs/material_frame.md). In the material frame the speed must stay >= 0 (material 1 "
             "and 2: a step whose speed would turn negative is rejected); the elastic law has no "
             "memory and is the same in both frames.",
             start=0, initial="exact", minimum=min(FRAME_KINDS), maximum=max(FRAME_KINDS),
             choices=tuple((k.code, k.label) for k in FRAME_REGISTRY)),
    _param("inflow_strain", "1", 0.0,
           "Nondimensional strain at which the material entering the span at x = 0 is relaxed "
           "(its strain upstream, on the pulley or guide; the material in the span at the start "
           "has the same history). Used only with frame = 1; with frame = 0 it must be 0."),
    _param("max_step", "s", 0.0,
           "Upper bound on the internal step of the integrator (classical RK4 for materials 0 "
           "and 1, ETDRK4 for material 2, whose stiff relaxation it integrates exactly); 0 = "
           "automatic (from the mode count, the material and its method, so that the "
           "integration error stays small).", minimum=0.0),
    _param("convergence_tolerance", "1", CONVERGENCE_TOLERANCE,
           "Tolerance of the estimated truncation error in N (the output truncation_error): a "
           "Warning is logged once per crossing, with the estimated error and the mode count "
           "predicted to meet the tolerance, or why no mode count converges.",
           minimum=NOISE_FLOOR, min_open=True, maximum=1.0),
    _param("f0", "1", _f0_start,
           "Initial nondimensional amplitude f_{i}(0) of sine mode {i} "
           "(w = L sum_n f_n sin(n pi x / L)).", size="n_modes"),
    _param("df0", "1", 0.0,
           "Initial nondimensional rate df_{i}/dtau of mode {i} (tau = c2 t / L).",
           size="n_modes"),
    # -- outputs (no direct feedthrough: they depend on the state only) ----------------------------
    _output("f", "1", "Nondimensional amplitude f_{i} of sine mode {i} (the paper's quantity; "
            "the physical modal amplitude is L f_{i}).", ("f0[{i}]",), size="n_modes"),
    _output("w_mid", "m", "Transverse displacement at midspan x = L/2.", ("L", "f0")),
    _output("dynamic_tension", "N",
            "Span-averaged perturbed tension A sigma from the transverse vibration (for "
            "two-way coupling with the drive).", ("A", "E1", "T0", "f0")),
    _output("truncation_error", "1",
            "Estimated truncation error in N at the last update of the estimate (every "
            "communication point): the estimated max_x |w_N - w| (w the solution the modal series "
            "converges to) divided by the peak-hold amplitude of max_x |w_N| (held over 4 units of "
            "tau), the peak-relative error that convergence_tolerance is compared with (simulate's "
            "truncation.peak_error; 0 for the string at rest, inf without restoring stiffness at a "
            "support).", ("f0", "df0")),
)

_DOCS = (
    ("Model", """
<p>Transverse vibration w(x, t) of a string travelling axially between two fixed supports a
distance L apart, with a nonlinear (Lagrangian) strain and a viscoelastic material (Fung, Huang
&amp; Chen, J. Sound Vib. 1997). In nondimensional form (xi = x/L, tau = c2 t/L,
c2 = sqrt(T0/(rho A)), V = w/L, c = v/c2, T^ = T/T0):</p>
<pre>V_tt + 2 c V_xt + c' V_x + (c^2 - T^) V_xx = d/dx (s V_x),   V(0) = V(1) = 0,
e = V_x^2 / 2,   s = Ebar(0) e + int_0^tau Ebar'(tau - u) e(u) du,
Ebar(tau) = k1^2 [(1 - k2) + k2 exp(-k3 tau)],
k1^2 = E1 A / T0,  k2 = E1 / (E1 + E2),  k3 = (E1 + E2) L / (eta2 c2).</pre>
<p>The solution is expanded in N sine modes, V = sum f_n(tau) sin(n pi xi) (Galerkin), and
integrated with fixed steps (classical RK4 with the hereditary update at every stage; ETDRK4 for
the differential law); the hereditary integral is carried by an O(1)-per-step recursion (O(1)
memory per quadrature point, whatever the history length). N is fixed when the FMU is built
(<code>python build_fmu.py --modes N</code>); this FMU has N = {n_modes}.</p>
<p>Defaults: the paper's Fig. 4 case, k1 = 20, k2 = 0.5, k3 = 1000, f1(0) = 0.01 (the figure
itself also uses c = 0.2, i.e. speed = 0.2 c2 = {fig4_speed:.6g} m/s).
Derived defaults: c2 = {c2:.6g} m/s, one unit of tau = {tscale:.6g} s.</p>
<p>Frame of the hereditary law (parameter <code>frame</code>): 0 evaluates the integral at a fixed
point of the span, as the paper does; 1 lets the stress history travel with the material, which
enters the span at x = 0 relaxed at the strain <code>inflow_strain</code> (the internal variable
of each relaxation term is then a field along the span, z_tau + c z_x = k3 (e - z), carried by its
exact cosine moments and a record of the inflow). The material frame needs a speed &gt;= 0; the
elastic law has no memory and is the same in both frames.</p>"""),
    ("Inputs over a communication step", """
<p>For a step [t_k, t_k + h] the FMU uses the input values set before <code>fmi2DoStep</code>:
the tension T_k is held, the speed is v(t) = v_k + a_k (t - t_k) with the acceleration a_k held,
so speed and acceleration stay consistent; a master that sets only the speed gets
piecewise-constant speed and no acceleration term. Internal sub-steps (RK4, or ETDRK4 for the
differential law) land exactly on t_k + h; any communication step size is accepted.</p>"""),
    ("Outputs and two-way coupling", """
<p>No output depends directly on an input at the same communication point (the Outputs in the
ModelStructure list no dependencies), so feeding <code>dynamic_tension</code> back into the drive
that provides <code>tension</code> creates no algebraic loop.</p>
<p><code>truncation_error</code> is the estimated error of the N-mode series against the converged
one, relative to the peak amplitude (from the decay of the modal coefficients, the boundary law
of a travelling string and the drift of the retained modes; the viscostring package's
docs/truncation.md derives it and states where it fails). After every communication step it is
compared with <code>convergence_tolerance</code>: one Warning per crossing of the tolerance (a
crossing ends when the error falls to half the tolerance), in the words of the package's
<code>simulate</code>: when the error first exceeded it, the largest error of the excursion, and
the mode count predicted to meet the tolerance, or, where no mode count converges (the local
strain steepening, or no restoring stiffness at a support), why and what helps. The warning is
logged as soon as its verdict is known: at once where no mode count converges, otherwise when the
error falls back or at <code>fmi2Terminate</code>.</p>"""),
    ("Errors, statuses and logging", """
<p>Bad input never yields numbers that look valid. NaN or infinite inputs, tension &lt;= 0, a step
size &lt;= 0, a step that does not start at the current time, parameters out of range (checked on
leaving initialization mode, among them an <code>inflow_strain</code> other than 0 with
<code>frame</code> = 0), in the material frame a speed below 0 at the start or the end of the step,
and a state that became non-finite make <code>fmi2DoStep</code>
return <b>fmi2Discard</b> (the only failing status the pythonfmu wrapper can return without
tearing down the instance) and log a message naming the variable, its value and the allowed
range; the message carries status Error for a persistent failure (bad parameters, non-finite
state: every later step is rejected until an earlier FMU state is restored) and Discard for a
rejected step (the master may retry with other inputs). Supercritical speed (at or above
sqrt(T/(rho A))) is simulated and logged as a Warning (the step itself returns fmi2OK). Outputs
of an instance whose parameters are invalid, or whose state became non-finite, are NaN.</p>
<p>Note for FMPy users: <code>simulate_fmu</code> ends a co-simulation quietly at the first
Discard and returns the results up to that time; compare the last time in the result with the
stop time, or pass <code>debug_logging=True</code> to see the message. Drive the FMU with
<code>fmpy.fmi2.FMU2Slave</code> to get an exception on every failing call.</p>
<p>The pythonfmu wrapper forwards log messages only when the instance was created with
<b>loggingOn = true</b> (or after <code>fmi2SetDebugLogging</code>); enable it to see the
messages. Setting a fixed parameter after initialization, or an output, is refused with an
Error message and has no effect.</p>"""),
    ("FMU state", """
<p><code>canGetAndSetFMUstate</code> and <code>canSerializeFMUstate</code> are supported. A state
is an immutable binary snapshot (all variable values, time, solver state including the
hereditary memory, in the material frame with its record of the inflow, and the held inputs),
so restoring it twice replays identically, and a serialized state restores in another process
(instantiate and initialize the FMU, then <code>fmi2DeSerializeFMUstate</code> +
<code>fmi2SetFMUstate</code>; the state carries its own parameter values). A state of another build (other N) is refused with an Error message.</p>"""),
    ("Running the FMU", """
<p>This is a <a href="https://github.com/NTNU-IHB/PythonFMU">PythonFMU</a> (0.7) co-simulation
FMU: the binary embeds calls into the Python interpreter of the process that loads it. It needs
Python 3 with <b>numpy</b> and <b>scipy</b>; the model code itself (the viscostring package and
pythonfmu's Python part) is carried in the FMU's resources folder and loaded from there, never
from an installed copy.</p>
<ul>
<li>Python hosts (FMPy, ...): load it directly, e.g. <code>fmpy.simulate_fmu(path,
output_interval=1e-4, stop_time=0.1)</code> (for co-simulation <code>output_interval</code> is the
communication step).</li>
<li>Non-Python hosts on Linux must preload libpython of an interpreter that has numpy and scipy,
e.g. <code>LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0 your-tool ...</code>
(find yours with <code>python3 -c "import sysconfig; print(sysconfig.get_config_var('LIBDIR'))"</code>);
set PYTHONHOME/PYTHONPATH if that interpreter is not the system one.
On Windows the Python DLL must be on PATH.</li>
<li>The FMU steps on a compiled C kernel that it carries for the platform it was built on
(<code>resources/kernel/</code>; <code>build_fmu.py --kernel no</code> leaves it out). Each
instance logs one message saying what steps it: status OK "steps on the compiled kernel", or
status Warning "steps on numpy ... and is slower" with the reason (no library for this
platform, a library that does not load here); the results are the same either way to
round-off.</li>
<li>Several instances may live in one process (one per span); they share nothing. Two different
builds of this FMU (e.g. different N) in one process share the Python code of the one loaded
first (pythonfmu caches the slave module by name); each instance still uses its own mode count.</li>
</ul>"""),
)

#: The native build (fmi/native): the same model on the compiled step kernel, with the statuses
#: FMI 2.0 prescribes; these sections replace those of the same title.
_NATIVE_DOCS = (
    ("Errors, statuses and logging", """
<p>Every call answers with the status FMI 2.0 prescribes, and every failure is logged with a
message naming the variable, its value and the allowed range. A parameter or input value outside
its range (the range column below: NaN and infinities everywhere, L, rho, A, E1, eta2, T0 or the
tension &lt;= 0, E2 or max_step &lt; 0, a material or strain code not listed) makes the setter
return <code>fmi2Error</code>. Parameters whose combination has no nondimensional form (k1, k2,
k3, the internal step in tau or the start time overflowing or underflowing) and an
<code>inflow_strain</code> other than 0 with <code>frame</code> = 0 make
<code>fmi2ExitInitializationMode</code> return <code>fmi2Error</code>. A step size &lt;= 0, a step
that does not start at the FMU's time, inputs that overflow in nondimensional form, in the
material frame (<code>frame</code> = 1, material 1 or 2) a speed below 0 at the start or the end
of the step (the step is not taken), and a solver state that becomes non-finite make
<code>fmi2DoStep</code> return <code>fmi2Error</code>. A call
that FMI does not allow in the instance's current state returns <code>fmi2Error</code> naming the
function and the state.</p>
<p>After <code>fmi2Error</code> the instance is in FMI's error state: it accepts
<code>fmi2Reset</code>, <code>fmi2SetFMUstate</code> (an FMU state saved before the failure),
<code>fmi2FreeInstance</code>, the FMU-state functions, <code>fmi2SetDebugLogging</code> and
reading variables (outputs read NaN); everything else returns <code>fmi2Error</code>.</p>
<p>Warnings return fmi2Warning and are logged once per crossing: a supercritical speed (at or
above sqrt(T/(rho A)); the step is simulated) until the speed is subcritical again, a max_step
above the automatic step (when leaving initialization mode), a truncation error above
convergence_tolerance (see above). Error messages always reach the logger; warnings and Discard messages
only when logging is on (loggingOn in fmi2Instantiate, or fmi2SetDebugLogging with the
categories logStatusWarning, logStatusDiscard or logAll).</p>"""),
    ("FMU state", """
<p><code>canGetAndSetFMUstate</code> and <code>canSerializeFMUstate</code> are supported. A state
holds all variable values, the time and the solver state (modal state, strain at the last step,
hereditary memory, initial-layer step, held inputs, the warnings given; in the material frame
the frame memory with its record of the inflow, which grows as the run goes, so the state's length
grows with it), so restoring it twice
replays identically, and a serialized state restores in another process (instantiate the FMU,
then <code>fmi2DeSerializeFMUstate</code> + <code>fmi2SetFMUstate</code>; the state carries its
own parameter values). States carry a magic, the model identifier, the GUID, a layout hash, their
length and a checksum: a truncated, corrupted or foreign state (another build, e.g. another N)
is refused with <code>fmi2Error</code>.</p>"""),
    ("Running the FMU", """
<p>A self-contained binary compiled from C (the FMI 2.0 layer, this model and the compiled step
kernel of the viscostring package; all in <code>sources/</code>): no Python, no numpy and no
<code>LD_PRELOAD</code> at run time, so any FMI 2.0 co-simulation host loads it. It gives the
same numbers as the pythonfmu build of the same N. Several instances live in one process and run
in parallel threads; they share nothing, and all memory comes from the host's allocateMemory and
freeMemory callbacks. To rebuild the binary for another platform: <code>fmpy compile
ViscoelasticString.fmu</code> (fmpy's CMake project; a C99 compiler; link libm, and compile
without floating-point contraction, e.g. <code>-ffp-contract=off</code>, to keep the last bits).
</p>"""),
)


def documentation_values(config: dict) -> dict:
    """Numbers substituted into the documentation sections (``{n_modes}``, ``{c2}``, ...)."""
    return {"n_modes": config["n_modes"], "c2": _FIG4.wave_speed, "tscale": _FIG4.time_scale,
            "fig4_speed": 0.2 * _FIG4.wave_speed}


STRING_FMU = ModelInfo(
    model_name="ViscoelasticString",
    description=("Transverse vibration of an axially moving viscoelastic string (Fung, Huang & "
                 "Chen 1997): N-mode Galerkin model with a three-parameter (standard linear "
                 "solid) or elastic material; inputs speed, acceleration and tension of the span."),
    variables=VARIABLES,
    config={"n_modes": (DEFAULT_MODES, 1, MAX_MODES)},
    default_experiment={"startTime": 0.0, "stopTime": 0.1, "stepSize": 1e-4},
    capabilities=TABLE_SLAVE_CAPABILITIES,
    documentation=_DOCS,
    documentation_values=documentation_values,
    native_documentation=_NATIVE_DOCS,
    version=__version__,
)

