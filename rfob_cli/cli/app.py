"""Command-line interface: the only module that knows typer, exit codes and stderr.

Exit codes (every command):

* 0 -- success (a feasible design, every check passed);
* 1 -- a finding: no feasible design at these inputs, or a check failed;
* 2 -- bad input (invalid value, unknown option, malformed file).

Heavy modules are imported inside the commands that need them, so that
start-up stays close to that of ``import typer, rich, numpy``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any, Callable, NoReturn, Optional

import typer

from rfob_cli import TABLE_I
from rfob_cli.errors import RfobError

EXIT_OK = 0
EXIT_FINDING = 1
EXIT_BAD_INPUT = 2

app = typer.Typer(
    name="rfob",
    help=(
        "Design calculator for DOB/RFOB robust force control "
        "(Sariyildiz & Ohnishi, IEEE/ASME T-Mech 2014). "
        "Exit codes: 0 ok, 1 infeasible design or failed check, 2 bad input."
    ),
    # --install-completion / --show-completion (bash, zsh, fish, PowerShell);
    # only the full app has them, so a single command's start-up is unchanged
    add_completion=True,
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        from rfob_cli import __version__

        typer.echo(f"rfob {__version__}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """The options of rfob itself (its help text is the app's)."""

# Built-in defaults: Table I and Fig. 7 of the paper, from their one source.
DEFAULTS: dict[str, Any] = {
    "env": TABLE_I.env,
    "mass": TABLE_I.mass_kg,
    "thrust": TABLE_I.thrust_n_per_a,
    "gv": TABLE_I.g_v_rad_s,
    "d_env": TABLE_I.d_env_n_s_per_m,
    "k_env": TABLE_I.k_env_n_per_m,
    "alpha": TABLE_I.alpha,
}

EnvOpt = Annotated[
    Optional[str],
    typer.Option("--env", help=f"Environment model: damping, stiff or stiff-damping. [default: {TABLE_I.env}]"),
]
MassOpt = Annotated[Optional[float], typer.Option("--mass", help=f"Motor mass M_m [kg]. [default: {TABLE_I.mass_kg:g}]")]
ThrustOpt = Annotated[
    Optional[float],
    typer.Option("--thrust", help=f"Thrust coefficient K_F [N/A]; K_Fn = K_F. [default: {TABLE_I.thrust_n_per_a:g}]"),
]
GvOpt = Annotated[
    Optional[float], typer.Option("--gv", help=f"Velocity-filter cut-off g_v [rad/s]. [default: {TABLE_I.g_v_rad_s:g}]")
]
DEnvOpt = Annotated[
    Optional[float], typer.Option("--d-env", help=f"Environment damping D_env [N s/m]. [default: {TABLE_I.d_env_n_s_per_m:g}]")
]
KEnvOpt = Annotated[
    Optional[float], typer.Option("--k-env", help=f"Environment stiffness K_env [N/m]. [default: {TABLE_I.k_env_n_per_m:g}]")
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout, nothing else.")]
SchedulerOpt = Annotated[
    Optional[str],
    typer.Option("--scheduler", metavar="ADDRESS", help=(
        "Run the batches on the Dask cluster of this scheduler (tcp://HOST:PORT); needs "
        "pip install '.[distributed]'. Results are bit-identical to a local run.")),
]
ConfigOpt = Annotated[
    Optional[Path],
    typer.Option("--config", help="TOML file with the same keys as the options; flags override it."),
]


def _say(line: str) -> None:
    """One line on stderr, its control characters escaped (file names come from the user)."""
    from rfob_cli.io.files import printable

    typer.echo(printable(line), err=True)


# warnings of a run that are not its result (a deprecated spelling): said when the run gives an answer
# (exit 0 or 1), not beside a usage error, which is one line on its own (exit 2)
_DEFERRED: list[str] = []


def _warn_later(line: str) -> None:
    _DEFERRED.append(line)


def _flush_warnings(say: bool) -> None:
    lines = list(_DEFERRED)
    _DEFERRED.clear()
    for line in lines if say else ():
        _say(line)


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    _flush_warnings(say=code != EXIT_BAD_INPUT)
    _say(f"rfob: error: {message}")
    raise typer.Exit(code)


def _output_path(param: typer.CallbackParam, value: Optional[str]) -> Optional[str]:
    # checked when parsed, before the run whose result it is to hold
    if value is not None:
        from rfob_cli.io.files import OutputError, check_target

        try:
            check_target(value)
        except OutputError as exc:
            _fail(f"{param.opts[0]}: {exc}")
    return value


def _out_option(flag: str, help: str) -> Any:
    """An output-file option: a string (a Path would drop a trailing ``/``), checked when parsed."""
    return typer.Option(flag, help=help, metavar="PATH", callback=_output_path)


# domain parameter -> the option that sets it, where the names differ
_OPTION_OF = {"sample_time_s": "ts"}


def _option_name(parameter: str) -> str:
    return "--" + _OPTION_OF.get(parameter, parameter).replace("_", "-")


# The values of the command being run that a config file gave (not overridden
# by a flag): parameter -> "--config: key 'k-env' in FILE".  An error in one
# names the file and the key, not the flag the user did not type.
_FROM_FILE: dict[str, str] = {}


def _where(parameter: str) -> str:
    """What set ``parameter``: ``--config: key 'k-env' in FILE`` if the file did, else its option."""
    return _FROM_FILE.get(parameter) or _option_name(parameter)


def _error_text(exc: RfobError) -> str:
    parameter = getattr(exc, "parameter", None)
    if parameter is not None:
        where = _where(parameter)
        return f"{where}: {exc.detail}"  # type: ignore[attr-defined]
    return str(exc)


# the term a model does not have: (environment, parameter, why)
_NO_TERM = (("damping", "k_env", "the damping environment (Sec. IV-A) has no stiffness"),
            ("stiff", "d_env", "the stiff environment (Sec. IV-B) has no damping"))


def _merge(
    given: dict[str, Any], config: Optional[Path], allowed: set[str], defaults: set[str],
    either: frozenset[str] = frozenset(),
) -> dict[str, Any]:
    """Flags override the config file, which overrides the built-in defaults.

    ``either``: the keys whose file value may be a number or a string (:func:`~rfob_cli.io.toml.load_config`).
    """
    merged = {k: v for k, v in DEFAULTS.items() if k in defaults}
    if config is not None:
        from rfob_cli.io.toml import load_config  # tomllib only when asked for

        spellings: dict[str, str] = {}
        merged.update(load_config(config, allowed, spellings, either))
        _FROM_FILE.update({k: f"--config: key {key!r} in {config}" for k, key in spellings.items()
                           if given.get(k) is None})
    merged.update({k: v for k, v in given.items() if v is not None})
    # A value the chosen model has no term for is a mistake, not a no-op, from a flag or a file.
    env = merged.get("env")
    for model, term, why in _NO_TERM:
        if env == model and given.get(term) is not None:
            _fail(f"{_option_name(term)}: {why}; use --env stiff-damping")
        if env == model and term in _FROM_FILE:
            _fail(f"{_FROM_FILE[term]}: {why}; leave it out or use env = \"stiff-damping\"")
    return merged


def _run(body: Callable[[], int], error_text: Callable[[RfobError], str] = _error_text) -> None:
    """Run a command body, mapping rfob errors to one stderr line and exit 2
    (exit 1 for an :class:`~rfob_cli.errors.UndeterminedError`, a finding)."""
    from rfob_cli.errors import UndeterminedError

    _FROM_FILE.clear()  # one command a process, but the tests run many in one
    try:
        code = body()
    except UndeterminedError as exc:  # valid input, no trustworthy result: a finding
        _fail(error_text(exc), EXIT_FINDING)
    except RfobError as exc:
        _fail(error_text(exc))
    _flush_warnings(say=code != EXIT_BAD_INPUT)
    raise typer.Exit(code)


_NO_PREDICTION = object()  # a command whose document has no "predicted" block


def _emit(kind: str, result: Any, as_json: bool, title: str, predicted: Any = _NO_PREDICTION,
          verdict: str | None = None) -> None:
    """Print the result: its JSON document, or the rendered tables.  ``predicted`` (a Performance, or
    None without a loop) adds the predicted step and margins: ``result.predicted`` in JSON.  ``verdict``:
    why a result that is ``ok`` by itself is not (the document's ``ok`` and ``reasons`` follow it)."""
    if as_json:
        from rfob_cli.io.document import document, dumps, to_jsonable

        reasons = [result.reason] if result.reason else []
        doc = document(kind, ok=result.ok and verdict is None, reasons=reasons + ([verdict] if verdict else []),
                       loop=result.loop, result=result)
        if predicted is not _NO_PREDICTION:
            doc["result"]["predicted"] = None if predicted is None else to_jsonable(predicted)
        sys.stdout.write(dumps(doc) + "\n")
        return
    from rfob_cli.cli.console import make_console

    from rfob_cli.cli.render import render_performance, render_result

    console = make_console()
    render_result(console, result, title=title)
    if predicted is not _NO_PREDICTION and predicted is not None:
        console.print()
        render_performance(console, predicted, result.loop)
    if verdict:
        console.print(f"[bold red]not usable as implemented[/bold red]: {verdict}", highlight=False, soft_wrap=True)


_OBJECTIVE_KEYS = {"objective", "min_damping", "settling_time", "bandwidth"}
_DESIGN_KEYS = {"env", "mass", "thrust", "gv", "d_env", "k_env", "alpha", "xi", "eta", "gamma"} | _OBJECTIVE_KEYS

# how the free parameters of a design are chosen (every command that designs)
ObjectiveOpt = Annotated[Optional[str], typer.Option("--objective", help=(
    "How the paper's free parameters (xi, eta, gamma, the root k) are chosen: fast (smallest 2 % settling "
    "time of the force F = (1 + s/g) F_hat of eq. (28) with the damping floor on the loop with g_v) or paper (the paper's rules, Sec. IV). "
    "[default: fast]"))]
MinDampingOpt = Annotated[Optional[float], typer.Option("--min-damping", help=(
    "Floor on the damping ratio of the least-damped pole pair of the loop with the velocity filter, "
    "in (0, 1). [default: 0.4]"))]
SettlingTimeOpt = Annotated[Optional[float], typer.Option("--settling-time", help=(
    "Target 2 % settling time of the force F = (1 + s/g) F_hat of eq. (28) [s]: the admissible design closest to it."))]
BandwidthOpt = Annotated[Optional[float], typer.Option("--bandwidth", help=(
    "Target -3 dB bandwidth of the force F = (1 + s/g) F_hat of eq. (28) [rad/s]: the admissible design closest to it."))]


@app.command()
def design(
    env: EnvOpt = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    d_env: DEnvOpt = None,
    k_env: KEnvOpt = None,
    alpha: Annotated[
        Optional[float],
        typer.Option("--alpha", help="Nominal-inertia ratio alpha = M_mn K_F/(M_m K_Fn) splitting alpha*g into g. [default: 1]"),
    ] = None,
    xi: Annotated[
        Optional[float], typer.Option("--xi", help="Fix the damping ratio xi in (0, 1]. [default: chosen by --objective]")
    ] = None,
    eta: Annotated[
        Optional[float],
        typer.Option("--eta", help="Fix eta = p/(xi w_n) > 0, stiff environments. [default: chosen by --objective; "
                     "paper: 0.1, or Rule B's]"),
    ] = None,
    gamma: Annotated[
        Optional[float],
        typer.Option("--gamma", help="Fix gamma in (2D/(M g_v+2D), 1], damping environment. [default: chosen by "
                     "--objective; paper: 1]"),
    ] = None,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    settling_time: SettlingTimeOpt = None,
    bandwidth: BandwidthOpt = None,
    ts: Annotated[Optional[float], typer.Option(
        "--ts", help="Sample time of the predicted sampled loop [s]. [default: 0.0001]")] = None,
    delay: DelayOpt = None,
    discretization: DiscretizationOpt = None,
    ideal: Annotated[bool, typer.Option("--ideal", help=(
        "The paper's verdict: the exit code follows the constraints of eq. (28) only, not the stability of "
        "the loop with g_v and of the sampled loop."))] = False,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Design alpha*g, g_DOB = g_RFOB, M_mn and C_f for an environment (Sec. IV).

    Exit code 0: a feasible design whose loop with g_v and sampled loop are stable (with --ideal:
    a feasible design); 1: no feasible design at these inputs, or one the drive cannot run; 2: bad input.
    """
    given = dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env,
                 alpha=alpha, xi=xi, eta=eta, gamma=gamma, objective=objective, min_damping=min_damping,
                 settling_time=settling_time, bandwidth=bandwidth)

    def body() -> int:
        import rfob_cli as api

        params = _merge(given, config, _DESIGN_KEYS, _DESIGN_KEYS)
        # the design's loop as the drive runs it (the floor raised where it cannot run it)
        result = api.design_to_run(_implementation_changes(ts, discretization, delay), raise_floor=not ideal, **params)
        perf = None
        unusable: tuple[str, ...] = ()
        if result.loop is not None:
            from dataclasses import replace

            perf = api.predict_performance(result.loop)
            result = replace(result, warnings=result.warnings + api.robustness_warnings(
                perf, objective=result.inputs.objective.name))
            if result.feasible and not ideal:
                unusable = api.implementation_findings(perf)
        verdict = None
        if unusable:
            # the objective's floor bounds the loop with g_v, not the sampled loop: a higher one often
            # gives a design the drive can run (rfob_cli.analysis.drive); a floor not given has been
            # raised already as far as it helps
            floor = "a higher --min-damping, " if result.inputs.objective.name != "paper" \
                and params.get("min_damping") is not None else ""
            verdict = ("the design meets the paper's constraints but the drive cannot run it: " + "; ".join(unusable)
                       + f" ({floor}a shorter --ts, another --discretization or environment model; --ideal for the "
                       "paper's verdict)")
        _emit("design", result, as_json, f"Design ({result.inputs.env.value} environment)", predicted=perf,
              verdict=verdict)
        if not result.feasible and not as_json:
            _say(f"rfob: no feasible design: {result.reason}")
        if verdict and not as_json:
            _say(f"rfob: {verdict}")
        return EXIT_OK if result.feasible and not verdict else EXIT_FINDING

    _run(body)


_CHECK_KEYS = {
    "env", "mass", "thrust", "gv", "d_env", "k_env", "alpha", "alpha_g", "g_dob", "g_rfob", "c_f", "beta",
}


@app.command("check-bounds")
def check_bounds(
    c_f: Annotated[Optional[float], typer.Option("--c-f", help="Force gain C_f [1/kg] (required).")] = None,
    alpha_g: Annotated[
        Optional[float], typer.Option("--alpha-g", help="alpha*g_DOB [rad/s] (or give --alpha with --g-dob).")
    ] = None,
    alpha: Annotated[
        Optional[float], typer.Option("--alpha", help="Nominal-inertia ratio alpha. [default: 1]")
    ] = None,
    g_dob: Annotated[Optional[float], typer.Option("--g-dob", help="DOB cut-off g_DOB [rad/s].")] = None,
    g_rfob: Annotated[
        Optional[float], typer.Option("--g-rfob", help="RFOB cut-off g_RFOB [rad/s]. [default: g_DOB]")
    ] = None,
    beta: Annotated[
        Optional[float],
        typer.Option("--beta", help="beta = M_mn K_F_hat/(M_hat K_Fn). [default: alpha, perfect identification]"),
    ] = None,
    env: EnvOpt = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    d_env: DEnvOpt = None,
    k_env: KEnvOpt = None,
    ts: Annotated[Optional[float], typer.Option("--ts", help="Sample time of the sampled loop [s]. [default: 0.0001]")] = None,
    delay: DelayOpt = None,
    discretization: DiscretizationOpt = None,
    require: Annotated[
        Optional[str],
        typer.Option("--require", help="Comma list of the checks that set the exit code: 5, band, alpha<=beta, "
                     "stability, stability_gv, stability_sampled. [default: all]"),
    ] = None,
    ideal: Annotated[
        bool, typer.Option("--ideal", help="The paper's verdict: --require 5,band,alpha<=beta,stability.")
    ] = False,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Check a given design against (5), (16)/(23)/(35), alpha <= beta and stability, and as implemented:
    with the velocity filter and sampled (Ts, discretisation, delay), with its margins.

    Exit code 0: every required check passes; 1: a required check fails; 2: bad input.
    """
    given = dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env, alpha=alpha,
                 alpha_g=alpha_g, g_dob=g_dob, g_rfob=g_rfob, c_f=c_f, beta=beta)

    def body() -> int:
        import rfob_cli as api

        # No built-in alpha here: it may be implied by --alpha-g and --g-dob.
        params = _merge(given, config, _CHECK_KEYS, _CHECK_KEYS - {"alpha"})
        if ideal and require is not None:
            _fail("--ideal: give --ideal or --require, not both")
        required = ("5", "band", "alpha<=beta", "stability") if ideal else \
            (None if require is None else tuple(r.strip() for r in require.split(",")))
        loop = _implementation(api.make_check_inputs(**params), ts, discretization, delay)
        result = api.check(loop, require=required)
        # the loop as given: its predicted step (its sampled loop and margins are the check's own)
        perf = api.predict_performance(result.loop, sampled=result.sampled,
                                       margins_with_velocity_filter=result.margins_continuous)
        _emit("check-bounds", result, as_json, f"Design as given ({result.loop.env.value} environment)",
              predicted=perf)
        return EXIT_OK if result.feasible else EXIT_FINDING

    _run(body)


# ---------------------------------------------------------------------------
# export

# the design parameters of the commands that design before they run (simulate, export)
DesignAlphaOpt = Annotated[Optional[float], typer.Option("--alpha", help="alpha for the design. [default: 1]")]
DesignXiOpt = Annotated[Optional[float], typer.Option("--xi", help="xi for the design.")]
DesignEtaOpt = Annotated[Optional[float], typer.Option("--eta", help="eta for the design.")]
DesignGammaOpt = Annotated[Optional[float], typer.Option("--gamma", help="gamma for the design.")]

_EXPORT_FORMATS = ("json", "c", "python", "markdown")
DiscretizationOpt = Annotated[
    Optional[str],
    typer.Option("--discretization", help=(
        "Filter discretisation: zoh, tustin, backward-euler or forward-euler for all three filters, "
        "or per filter as velocity=M,dob=M,rfob=M (the rest zoh). [default: zoh, or the design file's]")),
]
DelayOpt = Annotated[
    Optional[int],
    typer.Option("--delay", help="Computation delay [samples, 0-8]: the drive applies the current this many "
                 "samples after it is computed. [default: 0, or the design file's]"),
]


# v_s of k_clmb tanh(v/v_s), eq. (41): range LIMITS["coulomb_velocity"] (rfob_cli.loop.validation)
CoulombVelocityOpt = Annotated[Optional[float], typer.Option("--coulomb-velocity", help=(
    "True plant: smoothing velocity v_s [m/s] of its Coulomb friction k_clmb tanh(v/v_s), in [1e-6, 1]. "
    "[default: 0.001]"))]
CoulombVelocityHatOpt = Annotated[Optional[float], typer.Option("--coulomb-velocity-hat", help=(
    "RFOB's friction model: smoothing velocity v_s [m/s] of k_clmb_hat tanh(v_hat/v_s), in [1e-6, 1]. "
    "[default: the design file's, else 0.001]"))]


def _coulomb_velocity(parameter: str, value: Optional[float]) -> Optional[float]:
    """``value`` checked against ``LIMITS["coulomb_velocity"]``; errors name ``parameter``'s option or key."""
    if value is None:
        return None
    from rfob_cli import ParameterError, limited

    try:
        return limited("coulomb_velocity", value)
    except ParameterError as exc:
        raise ParameterError(parameter, exc.detail) from None


def _implementation(loop: Any, ts: Optional[float], discretization: Optional[str], delay: Optional[int]) -> Any:
    """``loop`` with the sample time, discretisation and delay the flags ask for (validated)."""
    from dataclasses import replace

    return replace(loop, **_implementation_changes(ts, discretization, delay))


def _implementation_changes(ts: Optional[float], discretization: Optional[str], delay: Optional[int]) -> dict:
    """The Loop fields of the sample time, discretisation and delay the flags ask for (validated)."""
    import rfob_cli as api

    changes: dict[str, Any] = {}
    if ts is not None:
        changes["sample_time_s"] = api.positive("ts", ts, "s")
    if discretization is not None:
        changes.update(api.discretization_spec("discretization", discretization))
    if delay is not None:
        if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= 8:
            _fail(f"{_where('delay')}: {delay!r} is invalid: allowed an integer from 0 to 8 samples")
        changes["delay_samples"] = delay
    return changes


def _given_loop(api: Any, what: str, design_file: Optional[Path], config: Optional[Path],
                design_given: dict[str, Any], loop_given: dict[str, Any], *, notes: Optional[list] = None,
                file_conflicts: tuple[str, ...], needs_c_f: tuple[str, ...],
                extra: frozenset[str] = frozenset(), implementation: Optional[dict] = None) -> Any:
    """The loop a command runs: from ``--design FILE``, given directly (``--c-f``, as check-bounds), or
    designed from the design options.  None: no feasible design (said on stderr, the caller exits 1).

    ``file_conflicts``: the loop options that cannot come with a design file; ``needs_c_f``: those that
    give a loop directly and so need ``--c-f``; ``extra``: the command's other config keys (the true
    plant of simulate, ...), which the caller reads with :func:`_merge` and which may come with a
    design file; ``notes``: a list the raised floor's warning is appended to, where the design raised
    it (besides its line on stderr).
    """
    if design_file is not None:
        in_file = set() if config is None else set(_merge({}, config, _DESIGN_KEYS | _CHECK_KEYS | extra, set()))
        if any(v is not None for v in design_given.values()) or in_file - extra \
                or any(loop_given[k] is not None for k in file_conflicts):
            _fail("--design: give the design file or the design options, not both")
        return api.read_design_file(design_file)
    if loop_given["c_f"] is not None:
        # a loop as given (as check-bounds): whether or not the paper's rules produce it
        if any(design_given.get(k) is not None for k in ("xi", "eta", "gamma", *_OBJECTIVE_KEYS)):
            _fail("--c-f: a loop given directly has no xi, eta, gamma or objective (those choose a design)")
        params = _merge({**{k: v for k, v in design_given.items() if k in _CHECK_KEYS}, **loop_given},
                        config, _CHECK_KEYS | extra, _CHECK_KEYS - {"alpha"})
        return api.make_check_inputs(**{k: v for k, v in params.items() if k in _CHECK_KEYS})
    if any(loop_given[k] is not None for k in needs_c_f):
        _fail("/".join(_option_name(k) for k in needs_c_f) + " give a loop directly: add --c-f")
    params = _merge(design_given, config, _DESIGN_KEYS | extra, _DESIGN_KEYS)
    # designed as `rfob design` designs for the drive (``implementation``: its Ts, delay, discretisation)
    designed = api.design_to_run(implementation, **{k: v for k, v in params.items() if k in _DESIGN_KEYS})
    if not designed.feasible:
        _say(f"rfob: no feasible design to {what}: {designed.reason}")
        return None
    said = _say_raised_floor(api, designed)
    if notes is not None:  # the caller carries the raise in its own result too (export's findings)
        notes.extend(said)
    return designed.loop


def _say_raised_floor(api: Any, designed: Any) -> list[str]:
    """On stderr, for a command that prints no design: the floor :func:`rfob_cli.design_to_run` raised
    (held back where the command then refuses its input, exit 2).  Returns the warnings said."""
    said = [w for w in designed.warnings if w.startswith(api.RAISED_FLOOR_WARNING)]
    for w in said:
        _warn_later(f"rfob: {w}")
    return said


_EXPORT_OPTIONS = {"sample_time_s": "--ts", "precision": "--precision", "delay_samples": "--delay",
                   "current_limit_a": "--current-limit", "viscous_friction_hat_n_s_per_m": "--viscous-hat",
                   "coulomb_friction_hat_n": "--coulomb-hat", "coulomb_smoothing_hat_m_per_s": "the design's v_s",
                   "disturbance_hat_n": "the design's F_d_hat",
                   "velocity_discretization": "--discretization", "dob_discretization": "--discretization",
                   "rfob_discretization": "--discretization"}


# export's config keys besides the design's: the drive's current limit and the RFOB's friction model
_EXPORT_EXTRA_KEYS = frozenset({"current_limit", "viscous_hat", "coulomb_hat", "coulomb_velocity_hat"})


@app.command()
def export(
    fmt: Annotated[str, typer.Option("--format", help="json, c (rfob_ctrl.h + rfob_ctrl.c), python or markdown.")] = "json",
    out: Annotated[
        Optional[Path], typer.Option("--out", help="Write the file(s) into this existing directory (atomically); "
                                     "without it a single-file format goes to stdout.")
    ] = None,
    ts: Annotated[Optional[float], typer.Option("--ts", help="Sample time Ts [s]. [default: 0.0001, or the design file's]")] = None,
    delay: DelayOpt = None,
    discretization: DiscretizationOpt = None,
    precision: Annotated[str, typer.Option("--precision", help="Arithmetic of the C export: float64 or float32.")] = "float64",
    design_file: Annotated[
        Optional[Path], typer.Option("--design", help="JSON written by `rfob design --json` (or check-bounds).")
    ] = None,
    c_f: Annotated[Optional[float], typer.Option("--c-f", help="Give the loop directly (as check-bounds): force gain C_f [1/kg].")] = None,
    alpha_g: Annotated[Optional[float], typer.Option("--alpha-g", help="With --c-f: alpha*g_DOB [rad/s].")] = None,
    g_dob: Annotated[Optional[float], typer.Option("--g-dob", help="With --c-f: g_DOB [rad/s].")] = None,
    g_rfob: Annotated[Optional[float], typer.Option("--g-rfob", help="RFOB cut-off g_RFOB [rad/s]. [default: g_DOB]")] = None,
    beta: Annotated[Optional[float], typer.Option("--beta", help="With --c-f: beta. [default: alpha]")] = None,
    env: EnvOpt = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    d_env: DEnvOpt = None,
    k_env: KEnvOpt = None,
    alpha: DesignAlphaOpt = None,
    xi: DesignXiOpt = None,
    eta: DesignEtaOpt = None,
    gamma: DesignGammaOpt = None,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    settling_time: SettlingTimeOpt = None,
    bandwidth: BandwidthOpt = None,
    current_limit: Annotated[Optional[float], typer.Option("--current-limit", help="Current saturation I_max [A]. [default: none]")] = None,
    viscous_hat: Annotated[Optional[float], typer.Option("--viscous-hat", help="RFOB viscous friction model [N s/m].")] = None,
    coulomb_hat: Annotated[Optional[float], typer.Option("--coulomb-hat", help="RFOB Coulomb friction model [N].")] = None,
    coulomb_velocity_hat: CoulombVelocityHatOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Export the discrete-time controller (C, Python, JSON, Markdown) with its sampled-loop verdict.

    Exit code 0: exported, the sampled loop is stable; 1: refused (unstable filter or sampled loop:
    no file written; --format json prints the refused document); 2: bad input.
    """
    design_given = dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env,
                        alpha=alpha, xi=xi, eta=eta, gamma=gamma, objective=objective, min_damping=min_damping,
                        settling_time=settling_time, bandwidth=bandwidth)
    loop_given = dict(c_f=c_f, alpha_g=alpha_g, g_dob=g_dob, g_rfob=g_rfob, beta=beta)

    def body() -> int:
        from dataclasses import replace

        import rfob_cli as api

        if fmt not in _EXPORT_FORMATS:
            _fail(f"--format: {fmt!r} is invalid: allowed one of {', '.join(_EXPORT_FORMATS)}")
        if fmt == "c" and out is None:
            _fail("--format c writes two files (rfob_ctrl.h, rfob_ctrl.c): give --out DIR")
        if out is not None and not out.is_dir():
            _fail(f"--out: {out} is not an existing directory")
        raised: list[str] = []
        loop = _given_loop(api, "export", design_file, config, design_given, loop_given, notes=raised,
                           file_conflicts=("c_f", "alpha_g", "g_dob", "beta"),
                           needs_c_f=("alpha_g", "g_dob", "beta"), extra=_EXPORT_EXTRA_KEYS,
                           implementation=_implementation_changes(ts, discretization, delay))
        if loop is None:
            return EXIT_FINDING
        nonlocal current_limit, viscous_hat, coulomb_hat, coulomb_velocity_hat  # flags over --config
        current_limit, viscous_hat, coulomb_hat, coulomb_velocity_hat = (_merge(
            dict(current_limit=current_limit, viscous_hat=viscous_hat, coulomb_hat=coulomb_hat,
                 coulomb_velocity_hat=coulomb_velocity_hat), config, _DESIGN_KEYS | _CHECK_KEYS | _EXPORT_EXTRA_KEYS,
            set()).get(k) for k in ("current_limit", "viscous_hat", "coulomb_hat", "coulomb_velocity_hat"))
        if g_rfob is not None and c_f is None:  # (a loop given directly has it already)
            loop = replace(loop, g_rfob_rad_s=api.limited("g_rfob", g_rfob))
        extras = {"current_limit_a": None if current_limit is None else api.positive("current_limit", current_limit, "A"),
                  "viscous_friction_hat_n_s_per_m": viscous_hat, "coulomb_friction_hat_n": coulomb_hat,
                  "coulomb_smoothing_hat_m_per_s": _coulomb_velocity("coulomb_velocity_hat", coulomb_velocity_hat)}
        for name, value in (("viscous_hat", viscous_hat), ("coulomb_hat", coulomb_hat)):
            if value is not None and not (value >= 0 and value != float("inf")):
                _fail(f"{_where(name)}: {value!r} is invalid: allowed a finite number >= 0")
        loop = replace(loop, **{k: v for k, v in extras.items() if v is not None})
        loop = _implementation(loop, ts, discretization, delay)
        try:
            result = api.export_controller(loop, precision=precision, notes=tuple(raised))
        except RfobError as exc:
            name = getattr(exc, "parameter", None)
            if name == "sample_time_s" and ts is None:  # the design's sample time, not a flag
                _fail(f"the sample time {exc.detail} (set it with --ts)")  # type: ignore[attr-defined]
            if name in _EXPORT_OPTIONS:
                _fail(f"{_EXPORT_OPTIONS[name]}: {exc.detail}")  # type: ignore[attr-defined]
            raise
        files = _export_files(api, result, fmt)
        if not result.ok:
            for reason in result.reasons:
                _say(f"rfob: export refused: {reason}")
            if fmt == "json" and out is None:
                sys.stdout.write(files["rfob_ctrl.json"])
            return EXIT_FINDING
        if out is None:
            (text,) = files.values()
            sys.stdout.write(text)
        else:
            from rfob_cli.io.files import atomic_write_files, printable

            written = atomic_write_files({out / name: text for name, text in files.items()})
            # plain text (no rich: start-up is part of the interface), the findings included
            for line in api.export_summary(result):
                typer.echo(line)
            for path in written:
                typer.echo(printable(f"wrote {path}"))
            return EXIT_OK
        for f in result.findings:  # stdout holds the file: the warnings go to stderr
            if f.severity == "warning":
                _say(f"rfob: warning: {f.message}")
        return EXIT_OK

    _run(body)


def _export_files(api: Any, result: Any, fmt: str) -> dict[str, str]:
    if fmt == "c":
        return api.render_c(result)
    if fmt == "python":
        return {"rfob_ctrl.py": api.render_python(result)}
    if fmt == "markdown":
        return {"rfob_ctrl.md": api.render_markdown(result)}
    from rfob_cli.io.document import document, dumps

    doc = document("export", ok=result.ok, reasons=result.reasons, loop=result.loop, result=result)
    return {"rfob_ctrl.json": dumps(doc) + "\n"}


# ---------------------------------------------------------------------------
# report


def _command_line(name: str, options: dict[str, Any]) -> str:
    """``rfob NAME --option value ...`` of the options given (None: not given), shell-quoted."""
    import shlex

    words = ["rfob", name]
    for key, value in options.items():
        if value is None or value is False:
            continue
        words.append(_option_name(key))
        if value is not True:
            words.append(str(value))
    return shlex.join(words)


@app.command()
def report(
    output: Annotated[Optional[str], _out_option(
        "--output", help="Write the HTML report to this file (atomically; required).")] = None,
    design_file: Annotated[
        Optional[Path], typer.Option("--design", help="JSON written by `rfob design --json`; else the design is "
                                     "computed from the options below.")
    ] = None,
    env: EnvOpt = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    d_env: DEnvOpt = None,
    k_env: KEnvOpt = None,
    alpha: DesignAlphaOpt = None,
    xi: DesignXiOpt = None,
    eta: DesignEtaOpt = None,
    gamma: DesignGammaOpt = None,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    settling_time: SettlingTimeOpt = None,
    bandwidth: BandwidthOpt = None,
    ts: Annotated[Optional[float], typer.Option(
        "--ts", help="Sample time Ts [s]. [default: 0.0001, or the design file's]")] = None,
    delay: DelayOpt = None,
    discretization: DiscretizationOpt = None,
    duration: Annotated[Optional[float], typer.Option(
        "--duration", help="Simulated time of the step [s]. [default: five predicted settling times, 0.05 to 2 s]")] = None,
    config: ConfigOpt = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print one JSON object on stdout (what was written and the verdict), nothing else.")] = False,
) -> None:
    """Write one self-contained HTML page reviewing a design: inputs, choices, constraints, poles, margins,
    predicted and simulated step, root locus, Bode, and the exported controller's coefficients (needs
    rfob[plot]).

    An infeasible design still gets its report (inputs and the reason), and exits 1.
    Exit code 0: written, feasible, every check passes, the simulated step follows the model and the
    controller exports; 1: written, with the reasons why not on stderr and at the top of the page; 2: bad
    input (nothing written).
    """
    given = {k: v for k, v in locals().items() if k in _DESIGN_KEYS}  # the options of rfob design

    def body() -> int:
        from dataclasses import replace

        import rfob_cli as api

        if output is None:
            _fail("--output: required: the HTML file to write (e.g. --output design.html)")
        if duration is not None and not (0.0 < duration <= 60.0):
            _fail(f"--duration: {duration!r} is invalid: allowed a number of seconds in (0, 60]")
        command = _command_line("report", {"design": design_file, **given, "ts": ts, "delay": delay,
                                           "discretization": discretization, "duration": duration,
                                           "config": config, "output": output})
        if design_file is not None:
            loop = _given_loop(api, "report", design_file, config, given, {}, file_conflicts=(), needs_c_f=())
            subject: Any = _implementation(loop, ts, discretization, delay)
            source = f"design file {design_file}"
        else:
            # designed as `rfob design` designs for the drive (the floor raised where it cannot run it)
            subject = api.design_to_run(_implementation_changes(ts, discretization, delay),
                                        **_merge(given, config, _DESIGN_KEYS, _DESIGN_KEYS))
            source = "design"
        result = api.gather_report(subject, command=command, source=source, duration_s=duration)
        page = api.render_report_html(result)
        from rfob_cli.io.files import atomic_write_text, printable

        atomic_write_text(output, page)
        if as_json:
            from rfob_cli.io.document import document, dumps

            summary = {"output": output, "sections": [sid for sid, _ in api.REPORT_SECTIONS],
                       "figures": page.count("<img "), "feasible": result.loop is not None and (
                           result.design is None or result.design.feasible),
                       "checks_pass": None if result.check is None else result.check.feasible,
                       "simulation_validated": None if result.validation is None else result.validation.validated,
                       "export_ok": None if result.export is None else result.export.ok}
            doc = document("report", ok=result.ok, reasons=result.reasons, loop=result.loop, result=summary)
            sys.stdout.write(dumps(doc) + "\n")
        else:
            typer.echo(printable(f"wrote {output}"))
        for reason in result.reasons:
            _say(f"rfob: {reason}")
        return EXIT_OK if result.ok else EXIT_FINDING

    _run(body)


# ---------------------------------------------------------------------------
# simulate

# Field names of the simulation dataclasses -> the options that set them, so
# that an error names what the user typed.
_SIM_OPTIONS = {
    "settings.duration_s": "--duration",
    "settings.sample_time_s": "--ts",
    "settings.substeps": "--substeps",
    "settings.initial_gap_m": "--gap",
    "plant.mass_kg": "--true-mass",
    "plant.thrust_coefficient_n_per_a": "--true-thrust",
    "plant.viscous_friction_n_s_per_m": "--viscous",
    "plant.coulomb_friction_n": "--coulomb",
    "plant.coulomb_smoothing_m_per_s": "--coulomb-velocity",
    "loop.coulomb_smoothing_hat_m_per_s": "--coulomb-velocity-hat",
    "environment.stiffness_n_per_m": "--true-k-env",
    "environment.damping_n_s_per_m": "--true-d-env",
    "environment.contact": "--contact",
    "loop.g_dob_rad_s": "g_DOB (--alpha/design)",
    "loop.g_rfob_rad_s": "--g-rfob",
    "loop.g_v_rad_s": "--gv",
    "loop.current_limit_a": "--current-limit",
    "loop.viscous_friction_hat_n_s_per_m": "--viscous-hat",
    "loop.coulomb_friction_hat_n": "--coulomb-hat",
    "loop.position_kp_per_s2": "--kp",
    "loop.position_kv_per_s": "--kv",
    "reference.kind": "--reference",
    "reference.amplitude_n": "--amplitude",
    "reference.ramp_time_s": "--ramp-time",
    "reference.period_s": "--period",
    "sensor.encoder_resolution_m": "--encoder-resolution",
    "sensor.noise_std_m": "--noise-std",
    "sensor.seed": "--seed",
    "monte_carlo.n_runs": "--runs",
    "monte_carlo.seed": "--seed",
    "monte_carlo.mass_tolerance": "--mass-tol",
    "monte_carlo.thrust_tolerance": "--thrust-tol",
    "monte_carlo.stiffness_range_n_per_m": "--k-env-range",
    "monte_carlo.damping_range_n_s_per_m": "--d-env-range",
}


def _sim_error_text(exc: RfobError, overrides: Optional[dict[str, str]] = None) -> str:
    parameter = getattr(exc, "parameter", None)
    options = {**_SIM_OPTIONS, **(overrides or {})}
    if parameter in options:
        option = options[parameter]
        where = _FROM_FILE.get(option[2:].replace("-", "_")) if option.startswith("--") else None
        text = f"{where or option}: {exc.detail}"  # type: ignore[attr-defined]
    elif parameter is not None and "." not in parameter:
        text = _error_text(exc)
    else:
        text = str(exc)
    return _rename_fields(text, options)


def _rename_fields(text: str, options: dict[str, str]) -> str:
    """``text`` with each field name of ``options`` replaced by its option."""
    # Longest names first so that e.g. settings.duration_s is not split.
    for field in sorted(options, key=len, reverse=True):
        text = text.replace(field, options[field])
    return text


def _parse_range(option: str, text: Optional[str], *, positive: bool = False) -> Optional[tuple[float, float]]:
    """``LO:HI`` as two floats; with ``positive``, finite with 0 < LO <= HI."""
    if text is None:
        return None
    import math

    from rfob_cli.errors import ParameterError

    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ParameterError(option, f"expected LO:HI (e.g. 1e3:1e5), got {text!r}") from None
    if positive and not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ParameterError(option, f"expected finite 0 < LO <= HI, got {text!r}")
    return lo, hi


# simulate's config keys besides the design's: the true plant, environment and friction, the RFOB's model
_SIM_EXTRA_KEYS = frozenset({"true_mass", "true_thrust", "true_d_env", "true_k_env", "viscous", "coulomb",
                             "coulomb_velocity", "viscous_hat", "coulomb_hat", "coulomb_velocity_hat", "contact"})


@app.command()
def simulate(
    design_file: Annotated[
        Optional[Path],
        typer.Option("--design", help="JSON written by `rfob design --json`; else the design is computed from the options below."),
    ] = None,
    env: EnvOpt = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    d_env: DEnvOpt = None,
    k_env: KEnvOpt = None,
    alpha: DesignAlphaOpt = None,
    xi: DesignXiOpt = None,
    eta: DesignEtaOpt = None,
    gamma: DesignGammaOpt = None,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    settling_time: SettlingTimeOpt = None,
    bandwidth: BandwidthOpt = None,
    config: ConfigOpt = None,
    beta: Annotated[
        Optional[float],
        typer.Option("--beta", help="RFOB beta = M_mn K_F_hat/(M_hat K_Fn) (identification error). [default: alpha]"),
    ] = None,
    g_rfob: Annotated[Optional[float], typer.Option("--g-rfob", help="RFOB cut-off [rad/s]. [default: g_DOB]")] = None,
    duration: Annotated[float, typer.Option("--duration", help="Simulated time [s].")] = 0.5,
    ts: Annotated[Optional[float], typer.Option(
        "--ts", help="Controller sample time Ts [s]. [default: the design file's, else 0.0001]")] = None,
    substeps: Annotated[int, typer.Option("--substeps", help="Plant sub-steps per sample (semi-implicit Euler).")] = 10,
    discretization: DiscretizationOpt = None,
    delay: DelayOpt = None,
    c_f: Annotated[Optional[float], typer.Option(
        "--c-f", help="Simulate a loop given directly (no design): force gain C_f [1/kg], with --alpha-g or --g-dob.")] = None,
    alpha_g: Annotated[Optional[float], typer.Option("--alpha-g", help="With --c-f: alpha*g_DOB [rad/s].")] = None,
    g_dob: Annotated[Optional[float], typer.Option("--g-dob", help="With --c-f: g_DOB [rad/s].")] = None,
    max_overshoot: Annotated[Optional[float], typer.Option(
        "--max-overshoot", help="Spec: largest overshoot of the true force [%] (exit 1 beyond).")] = None,
    max_settling: Annotated[Optional[float], typer.Option(
        "--max-settling", help="Spec: latest 2 % settling time of the true force after contact [s].")] = None,
    reference: Annotated[
        str, typer.Option("--reference", help="Force reference: step, ramp, square or profile (with --profile).")
    ] = "step",
    amplitude: Annotated[float, typer.Option("--amplitude", help="Reference amplitude [N].")] = 1.0,
    ramp_time: Annotated[float, typer.Option("--ramp-time", help="Ramp rise time [s].")] = 0.05,
    period: Annotated[float, typer.Option("--period", help="Square-wave period [s].")] = 0.2,
    profile: Annotated[
        Optional[Path], typer.Option("--profile", help="CSV with columns t [s], F_ref [N] (implies --reference profile).")
    ] = None,
    true_mass: Annotated[Optional[float], typer.Option("--true-mass", help="True motor mass [kg]. [default: --mass]")] = None,
    true_thrust: Annotated[Optional[float], typer.Option("--true-thrust", help="True K_F [N/A]. [default: --thrust]")] = None,
    true_d_env: Annotated[Optional[float], typer.Option("--true-d-env", help="True D_env [N s/m]. [default: design's]")] = None,
    true_k_env: Annotated[Optional[float], typer.Option("--true-k-env", help="True K_env [N/m]. [default: design's]")] = None,
    viscous: Annotated[Optional[float], typer.Option(
        "--viscous", help="True viscous friction k_vsc [N s/m] (eq. (41)). [default: 0]")] = None,
    coulomb: Annotated[Optional[float], typer.Option(
        "--coulomb", help="True Coulomb friction k_clmb [N] (eq. (41), tanh-smoothed). [default: 0]")] = None,
    coulomb_velocity: CoulombVelocityOpt = None,
    viscous_hat: Annotated[Optional[float], typer.Option(
        "--viscous-hat", help="RFOB's identified viscous friction [N s/m]. [default: the design file's, else 0]")] = None,
    coulomb_hat: Annotated[Optional[float], typer.Option(
        "--coulomb-hat", help="RFOB's identified Coulomb friction [N]. [default: the design file's, else 0]")] = None,
    coulomb_velocity_hat: CoulombVelocityHatOpt = None,
    noise_std: Annotated[float, typer.Option("--noise-std", help="Position measurement noise, std [m].")] = 0.0,
    encoder_resolution: Annotated[float, typer.Option("--encoder-resolution", help="Encoder resolution [m] (0: off).")] = 0.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of noise and Monte Carlo draws.")] = 0,
    current_limit: Annotated[Optional[float], typer.Option(
        "--current-limit", help="Current saturation |I| <= I_max [A]. [default: the design file's, else none]")] = None,
    gap: Annotated[float, typer.Option("--gap", help="Initial gap to the wall [m]: approach under position control first.")] = 0.0,
    kp: Annotated[Optional[float], typer.Option(
        "--kp", help="Approach position gain K_P [1/s^2] (Table II). [default: the design file's, else 1200]")] = None,
    kv: Annotated[Optional[float], typer.Option(
        "--kv", help="Approach velocity gain K_V [1/s] (Table II). [default: the design file's, else 90]")] = None,
    contact: Annotated[Optional[str], typer.Option(
        "--contact", help="unilateral (wall pushes only) or bilateral. [default: unilateral]")] = None,
    ideal_velocity: Annotated[bool, typer.Option("--ideal-velocity", help="Bypass the g_v velocity filter.")] = False,
    model_kind: Annotated[str, typer.Option("--model", help=(
        "The model a run must follow: sampled (the loop as implemented, linear, on the design plant: "
        "sampled, velocity filter, observers as discretised, delay) or eq28 (the paper's designed "
        "closed loop, eq. (28)).") )] = "sampled",
    runs: Annotated[Optional[int], typer.Option("--runs", help="Monte Carlo: number of drawn systems.")] = None,
    scheduler: SchedulerOpt = None,
    mass_tol: Annotated[float, typer.Option("--mass-tol", help="Monte Carlo: true mass uniform in M (1 +- tol).")] = 0.0,
    thrust_tol: Annotated[float, typer.Option("--thrust-tol", help="Monte Carlo: true K_F uniform in K_F (1 +- tol).")] = 0.0,
    k_env_range: Annotated[Optional[str], typer.Option("--k-env-range", help="Monte Carlo: K_env log-uniform in LO:HI [N/m].")] = None,
    d_env_range: Annotated[Optional[str], typer.Option("--d-env-range", help="Monte Carlo: D_env uniform in LO:HI [N s/m].")] = None,
    csv: Annotated[Optional[str], _out_option("--csv", help="Write the traces to this CSV file.")] = None,
    plot: Annotated[Optional[str], _out_option("--plot", help="Write force tracking and current to this PNG (needs rfob[plot]).")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Simulate the sampled force loop and check that it follows the model (--model).

    Exit code 0: follows the model (every Monte Carlo run does) and meets the spec; 1: does not; 2: bad input.
    """
    given = dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env,
                 alpha=alpha, xi=xi, eta=eta, gamma=gamma, objective=objective, min_damping=min_damping,
                 settling_time=settling_time, bandwidth=bandwidth)

    def body() -> int:

        from dataclasses import replace

        import rfob_cli as api

        # the drive's Ts as given (validated with the other overrides below; not judged here if invalid)
        drive = {**_implementation_changes(None, discretization, delay), **({} if ts is None else {"sample_time_s": ts})}
        designed_loop = _given_loop(api, "simulate", design_file, config, given,
                                    dict(c_f=c_f, alpha_g=alpha_g, g_dob=g_dob, beta=beta, g_rfob=g_rfob),
                                    file_conflicts=("c_f", "alpha_g", "g_dob"), needs_c_f=("alpha_g", "g_dob"),
                                    extra=_SIM_EXTRA_KEYS, implementation=drive)
        if designed_loop is None:
            return EXIT_FINDING
        # the true plant, environment and friction models: flags over --config
        nonlocal true_mass, true_thrust, true_d_env, true_k_env, viscous, coulomb, coulomb_velocity, \
            viscous_hat, coulomb_hat, coulomb_velocity_hat, contact
        true_mass, true_thrust, true_d_env, true_k_env, viscous, coulomb, coulomb_velocity, viscous_hat, \
            coulomb_hat, coulomb_velocity_hat, contact = (_merge(
                dict(true_mass=true_mass, true_thrust=true_thrust, true_d_env=true_d_env, true_k_env=true_k_env,
                     viscous=viscous, coulomb=coulomb, coulomb_velocity=coulomb_velocity, viscous_hat=viscous_hat,
                     coulomb_hat=coulomb_hat, coulomb_velocity_hat=coulomb_velocity_hat, contact=contact),
                config, _DESIGN_KEYS | _CHECK_KEYS | _SIM_EXTRA_KEYS, set()).get(k) for k in (
                    "true_mass", "true_thrust", "true_d_env", "true_k_env", "viscous", "coulomb",
                    "coulomb_velocity", "viscous_hat", "coulomb_hat", "coulomb_velocity_hat", "contact"))
        positive = api.positive
        plant = api.Plant(
            mass_kg=designed_loop.mass_kg if true_mass is None else positive("true_mass", true_mass, "kg"),
            thrust_coefficient_n_per_a=designed_loop.thrust_n_per_a if true_thrust is None
            else positive("true_thrust", true_thrust, "N/A"),
            viscous_friction_n_s_per_m=0.0 if viscous is None else viscous,
            coulomb_friction_n=0.0 if coulomb is None else coulomb,
            **({} if coulomb_velocity is None
               else {"coulomb_smoothing_m_per_s": _coulomb_velocity("coulomb_velocity", coulomb_velocity)}),
        )
        environment = api.Environment(
            stiffness_n_per_m=designed_loop.k_env_n_per_m if true_k_env is None else true_k_env,
            damping_n_s_per_m=designed_loop.d_env_n_s_per_m if true_d_env is None else true_d_env,
            contact="unilateral" if contact is None else contact,
        )
        # A flag overrides the loop's value (the design file's, or the Loop defaults).
        overrides = {"beta": None if beta is None else api.limited("beta", beta),
                     "g_rfob_rad_s": None if g_rfob is None else api.limited("g_rfob", g_rfob),
                     "sample_time_s": ts, "viscous_friction_hat_n_s_per_m": viscous_hat,
                     "coulomb_friction_hat_n": coulomb_hat, "current_limit_a": current_limit,
                     "coulomb_smoothing_hat_m_per_s": _coulomb_velocity("coulomb_velocity_hat", coulomb_velocity_hat),
                     "position_kp_per_s2": kp, "position_kv_per_s": kv}
        loop = replace(designed_loop, **{k: v for k, v in overrides.items() if v is not None})
        loop = _implementation(loop, None, discretization, delay)
        if profile is not None:
            ref = api.load_profile_csv(profile)
        elif reference == "profile":
            _fail("--reference profile: give the profile with --profile FILE.csv (columns t [s], F_ref [N])")
        else:
            ref = api.Reference(kind=reference, amplitude_n=amplitude, ramp_time_s=ramp_time, period_s=period)
        sensor = api.Sensor(encoder_resolution_m=encoder_resolution, noise_std_m=noise_std, seed=seed)
        settings = api.SimulationSettings(duration_s=duration, substeps=substeps, initial_gap_m=gap)
        streamed = api.exceeds_memory(loop, settings)  # traces over the memory budget: summary and CSV in chunks
        # Validation is against the *designed* model, whatever the true plant: the implemented loop on the
        # design plant (sampled), or the paper's eq. (28)
        if model_kind == "sampled":
            # the simulator's own limits first, so that a bad value is named as the user gave it
            api.validate_inputs(loop, plant, environment, ref, sensor, settings, ideal_velocity, streamed=streamed)
            model = api.SampledLoopModel.from_loop(loop, substeps=substeps, ideal_velocity=ideal_velocity)
        elif model_kind == "eq28":
            model = api.ClosedLoopModel.from_loop(designed_loop)
        else:
            _fail(f"--model: {model_kind!r} is not one of sampled, eq28")
        if runs is not None:
            return _simulate_batch(api, loop, plant, environment, ref, settings, sensor, model)
        if scheduler is not None:
            _fail("--scheduler distributes a Monte Carlo campaign; give --runs N")
        limits = None
        if max_overshoot is not None or max_settling is not None:
            limits = api.Spec(max_overshoot_percent=max_overshoot, max_settling_time_s=max_settling)
        if streamed:
            if limits is not None:
                api.check_spec_limits(limits)  # before the CSV is written
            result, report = _simulate_streamed(api, loop, plant, environment, ref, settings, sensor, model)
        else:
            result = _with_elapsed_bar(
                _samples(settings) * substeps / 10,
                lambda: api.simulate(loop, plant, environment, ref, settings, sensor, ideal_velocity=ideal_velocity),
            )
            report = api.validate(result, model)
        spec = None if limits is None else api.check_spec(report, limits)
        if csv is not None and not streamed:
            _write_traces(csv, result, report)
        if plot is not None:
            from rfob_cli.plots.simulation import plot_simulation

            plot_simulation(result, report, plot)
        if as_json:
            from rfob_cli.io.document import dumps, simulation_document

            sys.stdout.write(dumps(simulation_document(result, report, spec)) + "\n")
        else:
            from rfob_cli.cli.console import make_console

            from rfob_cli.cli.render import render_simulation

            source = str(design_file) if design_file is not None else ("loop as given" if c_f is not None else "design")
            render_simulation(make_console(), source, result, report, spec)
        return EXIT_OK if report.validated and (spec is None or spec.met) else EXIT_FINDING

    def _simulate_streamed(api, loop, plant, environment, ref, settings, sensor, model) -> tuple[Any, Any]:
        # a run whose traces exceed the memory budget: streamed (api.simulate_streamed), and refused
        # up front for what needs its traces in memory
        if plot is not None:
            _fail(f"--plot: needs the run's traces in memory: {api.memory_refusal(loop, settings)}; plot a shorter "
                  "run, or write this one with --csv (streamed)")
        samples = settings.duration_s / loop.sample_time_s * (2 if csv is not None else 1)  # both passes
        with _progress(int(samples), samples * substeps / 10) as advance:
            run = api.simulate_streamed(loop, plant, environment, ref, settings, sensor, model=model,
                                        ideal_velocity=ideal_velocity, csv_path=csv, progress=advance)
        return run.result, run.report

    def _simulate_batch(api, loop, plant, environment, ref, settings, sensor, model) -> int:
        spec = api.MonteCarloSpec(
            n_runs=runs, seed=seed, mass_tolerance=mass_tol, thrust_tolerance=thrust_tol,
            stiffness_range_n_per_m=_parse_range("k_env_range", k_env_range),
            damping_range_n_s_per_m=_parse_range("d_env_range", d_env_range),
        )
        if csv is not None or plot is not None:
            _fail("--csv and --plot write one run's traces; they do not combine with --runs")
        with _on_cluster(scheduler) as runner, _progress(runs, runs * _samples(settings)) as advance:
            batch = api.monte_carlo(loop, spec, plant, environment, ref, settings, sensor,
                                    ideal_velocity=ideal_velocity, model=model, progress=advance,
                                    runner=runner, keep_runs=False)
        if as_json:
            from rfob_cli.io.document import batch_document, dumps

            sys.stdout.write(dumps(batch_document(loop, batch)) + "\n")
        else:
            from rfob_cli.cli.console import make_console

            from rfob_cli.cli.render import render_batch

            render_batch(make_console(), loop, batch)
        return EXIT_OK if batch.n_validated == batch.n_runs else EXIT_FINDING

    _run(body, _sim_error_text)


# ---------------------------------------------------------------------------
# adapt


# `rfob adapt` keys (the options without --) -> the AdaptiveScenario field each sets (field of a
# ParameterError -> the key, so that an error names the option or the config key).  Any of them but
# objective and min-damping makes the scenario "custom" (based on --scenario).
_ADAPT_FIELDS = {
    "plant.mass_kg": "true_mass", "plant.thrust_coefficient_n_per_a": "true_thrust",
    "plant.viscous_friction_n_s_per_m": "viscous", "plant.coulomb_friction_n": "coulomb",
    "plant.coulomb_smoothing_m_per_s": "coulomb_velocity", "plant.external_force_n": "external_force",
    "coulomb_smoothing": "coulomb_velocity_hat", "loop.coulomb_smoothing_hat_m_per_s": "coulomb_velocity_hat",
    "environment.stiffness_n_per_m": "true_k_env", "environment.damping_n_s_per_m": "true_d_env",
    "initial_mass_kg": "mass", "loop.mass_kg": "mass", "initial_disturbance_hat_n": "disturbance_hat",
    "alpha": "alpha", "g_rad_s": "g_dob", "loop.g_dob_rad_s": "g_dob", "force_gain_per_kg": "c_f",
    "loop.c_f_per_kg": "c_f", "velocity_cutoff_rad_s": "gv", "loop.g_v_rad_s": "gv", "design_env": "env",
    "current_limit_a": "current_limit", "loop.current_limit_a": "current_limit",
    "loop.position_kp_per_s2": "kp", "loop.position_kv_per_s": "kv", "reference.amplitude_n": "amplitude",
    "duration_s": "duration", "settings.duration_s": "duration", "settings.sample_time_s": "ts",
    "loop.sample_time_s": "ts", "sample_time_s": "ts", "settings.substeps": "substeps",
    "sensor.noise_std_m": "noise_std", "sensor.encoder_resolution_m": "encoder_resolution",
    "gap_m": "gap", "start_s": "approach_start", "speed_m_per_s": "approach_speed",
    "excitation.start_s": "excitation_start", "excitation.duration_s": "excitation_duration",
    "min_identification_s": "min_identification",
    "no_update_window_s": "no_update_window", "contact_hold_s": "contact_hold",
    "min_damping": "min_damping", "design_min_damping": "min_damping", "design_objective": "objective",
}
_ADAPT_KEYS = {"scenario", "objective", "min_damping", *_ADAPT_FIELDS.values()}
# keys that shape the horizontal scenario's path (hold, then approach)
_PATH_KEYS = ("gap", "approach_start", "approach_speed")
# design and plant values checked against LIMITS (rfob_cli.loop.validation) under the name of their range
_ADAPT_LIMITS = {"true_mass": "mass", "mass": "mass", "true_thrust": "thrust", "alpha": "alpha", "g_dob": "g_dob",
                 "c_f": "c_f", "gv": "gv", "coulomb_velocity": "coulomb_velocity",
                 "coulomb_velocity_hat": "coulomb_velocity"}


def _adapt_error_text(exc: RfobError) -> str:
    # a message naming other fields (the simulator's cross-checks) names their options; only names
    # with a unit suffix or a dot are rewritten in the text (a bare "alpha" is a word of many messages)
    fields = {field: _option_name(key) for field, key in _ADAPT_FIELDS.items()
              if "." in field or field.endswith(("_s", "_kg", "_n", "_a", "_m", "_per_kg"))}
    key = _ADAPT_FIELDS.get(getattr(exc, "parameter", None) or "")
    if key is not None:
        return _rename_fields(f"{_where(key)}: {exc.detail}", {**_SIM_OPTIONS, **fields})  # type: ignore[attr-defined]
    return _sim_error_text(exc, fields)


def _limited_as(parameter: str, limit: str, value: Any) -> float:
    """``value`` in ``LIMITS[limit]``; an error names ``parameter`` (its option or config key)."""
    from rfob_cli import ParameterError, limited

    try:
        return limited(limit, value)
    except ParameterError as exc:
        raise ParameterError(parameter, exc.detail) from None


def _adapt_scenario(ad: Any, v: dict[str, Any]) -> Any:
    """The scenario of `rfob adapt`: the preset ``v["scenario"]`` with the given keys replacing its fields.

    Every value is checked (LIMITS for the plant and design, the engine's and the simulator's ranges for
    the rest, each error naming its option or config key); the name is ``custom`` once a key changes the
    preset (objective and min-damping choose the re-design, they do not change the scenario).
    """
    from dataclasses import replace

    from rfob_cli import GRAVITY_M_S2

    name = v.get("scenario") or "horizontal"
    presets = {"horizontal": ad.scenario_horizontal, "vertical": ad.scenario_vertical}
    if name not in presets:
        _fail(f"{_where('scenario')}: must be horizontal or vertical, got {name!r}")
    sc = presets[name]()
    for key, limit in _ADAPT_LIMITS.items():
        if v.get(key) is not None:
            v[key] = _limited_as(key, limit, v[key])
    given = {k: (float(x) if isinstance(x, int) and not isinstance(x, bool) and k != "substeps" else x)
             for k, x in v.items() if x is not None and k not in ("scenario", "objective", "min_damping")}
    plant, env, ident, sensor = sc.plant, sc.environment, sc.identification, sc.sensor
    vertical = name == "vertical"
    fields = {"true_mass": "mass_kg", "true_thrust": "thrust_coefficient_n_per_a",
              "viscous": "viscous_friction_n_s_per_m", "coulomb": "coulomb_friction_n",
              "coulomb_velocity": "coulomb_smoothing_m_per_s", "external_force": "external_force_n"}
    plant = replace(plant, **{f: given[k] for k, f in fields.items() if k in given})
    if vertical and "true_mass" in given and "external_force" not in given:  # gravity follows the mass
        plant = replace(plant, external_force_n=plant.mass_kg * GRAVITY_M_S2)
    env = replace(env, **{f: given[k] for k, f in (("true_k_env", "stiffness_n_per_m"),
                                                   ("true_d_env", "damping_n_s_per_m")) if k in given})
    changes: dict[str, Any] = {f: given[k] for k, f in (
        ("alpha", "alpha"), ("g_dob", "g_rad_s"), ("c_f", "force_gain_per_kg"), ("gv", "velocity_cutoff_rad_s"),
        ("env", "design_env"), ("current_limit", "current_limit_a"), ("kp", "position_kp_per_s2"),
        ("kv", "position_kv_per_s"), ("duration", "duration_s"), ("ts", "sample_time_s"), ("substeps", "substeps"),
        ("disturbance_hat", "initial_disturbance_hat_n"), ("min_identification", "min_identification_s"),
        ("no_update_window", "no_update_window_s"), ("contact_hold", "contact_hold_s")) if k in given}
    if "mass" in given:  # the initial estimate M_hat: the DOB's M_mn = alpha M_hat, the RFOB's M_hat
        changes["initial_mass_kg"] = given["mass"]
        ident = replace(ident, nominal_mass_kg=given["mass"])
        if vertical and "disturbance_hat" not in given:  # gravity compensated with M_hat, as the paper
            changes["initial_disturbance_hat_n"] = -given["mass"] * GRAVITY_M_S2
    hat = given.get("coulomb_velocity_hat", given.get("coulomb_velocity"))
    if hat is not None:  # the friction model of the identification and of the RFOB (default: the plant's)
        ident = replace(ident, coulomb_smoothing_m_per_s=hat)
    if "amplitude" in given:
        changes["reference"] = replace(sc.reference, amplitude_n=given["amplitude"])
    sensor = replace(sensor, **{f: given[k] for k, f in (("noise_std", "noise_std_m"),
                                                         ("encoder_resolution", "encoder_resolution_m")) if k in given})
    if sc.excitation is not None and "excitation_duration" in given:  # its fade-in and fade-out must fit
        from rfob_cli import ParameterError

        duration, fade = given["excitation_duration"], sc.excitation.fade_s
        if not (duration >= 2 * fade and duration > 0):
            raise ParameterError("excitation.duration_s", f"{duration!r} is invalid: allowed >= {2 * fade:g} "
                                 f"(the {fade:g} s fade-in and fade-out)")
    if sc.excitation is not None and ("excitation_start" in given or "excitation_duration" in given):
        changes["excitation"] = replace(sc.excitation, start_s=given.get("excitation_start", sc.excitation.start_s),
                                        duration_s=given.get("excitation_duration", sc.excitation.duration_s))
    path = [k for k in _PATH_KEYS if k in given]
    if path:
        if vertical:
            _fail(f"{_where(path[0])}: shapes the horizontal scenario's path (hold, then approach); the vertical "
                  "scenario's (force control, release, retract, approach) is fixed: use scenario horizontal")
        start = given.get("approach_start", sc.waypoints_time_s[1])
        gap = given.get("gap", -sc.waypoints_position_m[0])
        speed = given.get("approach_speed", (sc.waypoints_position_m[2] - sc.waypoints_position_m[1])
                          / (sc.waypoints_time_s[2] - sc.waypoints_time_s[1]))
        times, positions = ad.approach_path(gap, start, speed)
        changes.update(waypoints_time_s=times, waypoints_position_m=positions, initial_position_m=-gap)
    sc = replace(sc, plant=plant, environment=env, identification=ident, sensor=sensor, **changes)
    if v.get("objective") is not None:
        if v["objective"] not in ("fast", "paper"):
            _fail(f"{_where('objective')}: {v['objective']!r} is invalid: allowed fast or paper for the re-design")
        sc = replace(sc, design_objective=v["objective"])
    if v.get("min_damping") is not None:
        sc = replace(sc, design_min_damping=v["min_damping"])
    # the timing must reach contact, and the identification must happen in free motion
    last = max(sc.release_times_s, default=0.0)
    if "duration" in given and 0.0 < sc.duration_s <= last:
        _fail(f"{_where('duration')}: {sc.duration_s:g} s ends before the {name} scenario's switch to position "
              f"control at {last:g} s; give more than {last:g} s")
    if not vertical:
        start, reach = sc.waypoints_time_s[1], sc.waypoints_time_s[1] - sc.waypoints_position_m[0] / (
            (sc.waypoints_position_m[2] - sc.waypoints_position_m[1]) / (sc.waypoints_time_s[2] - sc.waypoints_time_s[1]))
        if given.keys() & {"duration", *_PATH_KEYS} and sc.duration_s <= reach:
            _fail(f"{_where('duration' if 'duration' in given else path[0] if path else 'duration')}: the run "
                  f"ends at {sc.duration_s:g} s, before contact at {reach:g} s (approach-start + gap/approach-speed)")
        ex = sc.excitation
        if ex is not None and given.keys() & {"excitation_start", "excitation_duration", *_PATH_KEYS} \
                and ex.start_s + ex.duration_s > start:
            _fail(f"{_where('excitation_duration' if 'excitation_duration' in given else 'excitation_start')}: "
                  f"the excitation ends at {ex.start_s + ex.duration_s:g} s, after the approach starts at "
                  f"{start:g} s (the plant is identified in free motion)")
    if given:
        sc = replace(sc, name="custom")
    return sc, name, sorted(given)


def _deprecated_adapt_env(new: Optional[float], old: Optional[float], flag: str) -> Optional[float]:
    """adapt's --k-env/--d-env were the true environment: --true-k-env/--true-d-env now, as simulate."""
    if old is None:
        return new
    if new is not None:
        _fail(f"--{flag}: the old spelling of --true-{flag}; give one of them")
    _warn_later(f"rfob: warning: adapt --{flag} is deprecated: the true environment is --true-{flag} (as simulate; "
                f"--{flag} is the environment a design assumes)")
    return old


@app.command()
def adapt(
    scenario: Annotated[Optional[str], typer.Option("--scenario", help=(
        "horizontal (Table II, Fig. 11b vs Fig. 12) or vertical (Fig. 10): the preset the other options "
        "change (then the scenario is custom). [default: horizontal]"))] = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Simulated time [s]. [default: 15]")] = None,
    ts: Annotated[Optional[float], typer.Option("--ts", help="Controller sample time Ts [s]. [default: 0.0001]")] = None,
    substeps: Annotated[Optional[int], typer.Option("--substeps", help="Plant sub-steps per sample. [default: 10]")] = None,
    true_mass: Annotated[Optional[float], typer.Option("--true-mass", help=(
        "True motor mass M_m [kg] (vertical: gravity M_m g follows it). [default: the scenario's]"))] = None,
    true_thrust: Annotated[Optional[float], typer.Option("--true-thrust", help=(
        "True K_F [N/A] (K_Fn = K_F). [default: the scenario's]"))] = None,
    viscous: Annotated[Optional[float], typer.Option("--viscous", help=(
        "True viscous friction k_vsc [N s/m] (eq. (41)). [default: the scenario's]"))] = None,
    coulomb: Annotated[Optional[float], typer.Option("--coulomb", help=(
        "True Coulomb friction k_clmb [N] (eq. (41), tanh-smoothed). [default: the scenario's]"))] = None,
    coulomb_velocity: CoulombVelocityOpt = None,
    coulomb_velocity_hat: Annotated[Optional[float], typer.Option("--coulomb-velocity-hat", help=(
        "RFOB's friction model and the identification's regressor: smoothing velocity v_s [m/s] of "
        "k_clmb_hat tanh(v_hat/v_s), in [1e-6, 1]. [default: --coulomb-velocity]"))] = None,
    external_force: Annotated[Optional[float], typer.Option("--external-force", help=(
        "Constant external force F_ext [N] along +x (gravity +M g on a vertical axis). "
        "[default: the scenario's]"))] = None,
    true_k_env: Annotated[Optional[float], typer.Option("--true-k-env", help=(
        "True K_env [N/m] (constant over the run). [default: the scenario's]"))] = None,
    true_d_env: Annotated[Optional[float], typer.Option("--true-d-env", help=(
        "True D_env [N s/m] (constant over the run). [default: the scenario's]"))] = None,
    k_env_old: Annotated[Optional[float], typer.Option("--k-env", hidden=True, help="Deprecated: --true-k-env.")] = None,
    d_env_old: Annotated[Optional[float], typer.Option("--d-env", hidden=True, help="Deprecated: --true-d-env.")] = None,
    mass: Annotated[Optional[float], typer.Option("--mass", help=(
        "Motor mass M_m [kg] the initial design assumes: M_hat before identification (M_mn = alpha M_hat). "
        "[default: the scenario's]"))] = None,
    disturbance_hat: Annotated[Optional[float], typer.Option("--disturbance-hat", help=(
        "RFOB's constant disturbance F_d_hat [N] before identification (vertical: -M_hat g). "
        "[default: the scenario's]"))] = None,
    alpha: Annotated[Optional[float], typer.Option("--alpha", help=(
        "Nominal-inertia ratio alpha of every design (and beta). [default: the scenario's]"))] = None,
    g_dob: Annotated[Optional[float], typer.Option("--g-dob", help=(
        "Initial g_DOB = g_RFOB [rad/s]. [default: the scenario's]"))] = None,
    c_f: Annotated[Optional[float], typer.Option("--c-f", help="Initial force gain C_f [1/kg]. [default: the scenario's]")] = None,
    gv: Annotated[Optional[float], typer.Option("--gv", help=(
        "Velocity-filter cut-off g_v [rad/s] of the loop and of the re-design. [default: 1000]"))] = None,
    env: Annotated[Optional[str], typer.Option("--env", help=(
        "Environment model of the re-design: damping, stiff or stiff-damping. [default: stiff-damping]"))] = None,
    kp: Annotated[Optional[float], typer.Option("--kp", help="Position gain K_P [1/s^2] (Table II). [default: 1200]")] = None,
    kv: Annotated[Optional[float], typer.Option("--kv", help="Velocity gain K_V [1/s] (Table II). [default: 90]")] = None,
    current_limit: Annotated[
        Optional[float], typer.Option("--current-limit", help="Current saturation I_max [A] (bounds the fixed design's oscillation).")
    ] = None,
    amplitude: Annotated[Optional[float], typer.Option("--amplitude", help=(
        "Force reference step from each contact [N]. [default: 2]"))] = None,
    gap: Annotated[Optional[float], typer.Option("--gap", help=(
        "Horizontal path: initial gap to the wall [m], in (0, 1]. [default: 0.015]"))] = None,
    approach_start: Annotated[Optional[float], typer.Option("--approach-start", help=(
        "Horizontal path: start of the approach [s]. [default: 4]"))] = None,
    approach_speed: Annotated[Optional[float], typer.Option("--approach-speed", help=(
        "Horizontal path: approach speed [m/s], in (0, 1]. [default: 0.01]"))] = None,
    excitation_start: Annotated[Optional[float], typer.Option("--excitation-start", help=(
        "Start of the multisine excitation in free motion [s]. [default: the scenario's]"))] = None,
    excitation_duration: Annotated[Optional[float], typer.Option("--excitation-duration", help=(
        "Length of the excitation [s] (> 0.5 s: 0.25 s fades). [default: the scenario's]"))] = None,
    min_identification: Annotated[Optional[float], typer.Option("--min-identification", help=(
        "Earliest plant update after the start of a free episode [s]. [default: 1]"))] = None,
    no_update_window: Annotated[Optional[float], typer.Option("--no-update-window", help=(
        "No re-design within this time after contact [s]. [default: 0.5]"))] = None,
    contact_hold: Annotated[Optional[float], typer.Option("--contact-hold", help=(
        "Re-design only after this long uninterrupted contact [s]. [default: 0.3]"))] = None,
    noise_std: Annotated[Optional[float], typer.Option("--noise-std", help="Position noise std [m].")] = None,
    encoder_resolution: Annotated[
        Optional[float], typer.Option("--encoder-resolution", help="Encoder resolution [m].")
    ] = None,
    compare_fixed: Annotated[
        bool, typer.Option("--compare/--no-compare", help="Also run the fixed design on the same scenario.")
    ] = True,
    objective: Annotated[Optional[str], typer.Option("--objective", help=(
        "Objective of the re-design: fast or paper (as `rfob design --objective`). [default: fast]"))] = None,
    min_damping: MinDampingOpt = None,
    config: ConfigOpt = None,
    csv: Annotated[Optional[str], _out_option("--csv", help="Write the adaptive run's traces and estimates to this CSV.")] = None,
    plot: Annotated[Optional[str], _out_option("--plot", help="Write force (adaptive vs fixed) and applied gains to this PNG.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Simulate the adaptive RFOB of Fig. 6: identify, re-design by Sec. IV, compare with the fixed design.

    The scenario is --scenario's preset; the plant, friction, environment, initial design and timing
    options (or the same keys in --config FILE.toml) change it into a custom one.

    Exit code 0: the adaptive run settles (2 %) without diverging; 1: it does not (a Coulomb-friction
    limit cycle that holds it out of the band is named as such); 2: bad input.
    """
    given = dict(scenario=scenario, duration=duration, ts=ts, substeps=substeps, true_mass=true_mass,
                 true_thrust=true_thrust, viscous=viscous, coulomb=coulomb, coulomb_velocity=coulomb_velocity,
                 coulomb_velocity_hat=coulomb_velocity_hat, external_force=external_force,
                 true_k_env=true_k_env, true_d_env=true_d_env, mass=mass, disturbance_hat=disturbance_hat,
                 alpha=alpha, g_dob=g_dob, c_f=c_f, gv=gv, env=env, kp=kp, kv=kv, current_limit=current_limit,
                 amplitude=amplitude, gap=gap, approach_start=approach_start, approach_speed=approach_speed,
                 excitation_start=excitation_start, excitation_duration=excitation_duration,
                 min_identification=min_identification, no_update_window=no_update_window,
                 contact_hold=contact_hold, noise_std=noise_std, encoder_resolution=encoder_resolution,
                 objective=objective, min_damping=min_damping)

    def body() -> int:
        import rfob_cli as ad

        given["true_k_env"] = _deprecated_adapt_env(true_k_env, k_env_old, "k-env")
        given["true_d_env"] = _deprecated_adapt_env(true_d_env, d_env_old, "d-env")
        sc, preset, changed = _adapt_scenario(ad, _merge(given, config, _ADAPT_KEYS, set()))
        with _progress(100, _samples(sc) * 8, "adapting") as advance:
            progress = None if advance is None else _fraction_progress(advance)
            if compare_fixed:
                adaptive, fixed, comparison = ad.adapt(sc, progress=progress)
            else:
                adaptive, fixed, comparison = ad.run_adaptive(sc, progress=progress), None, None
        if csv is not None:
            from rfob_cli.io.csvfiles import write_csv_atomic

            write_csv_atomic(csv, adaptive.columns(estimates=True))
        if plot is not None:
            from rfob_cli.plots.adaptive import plot_adaptive

            plot_adaptive(adaptive, fixed, plot)
        metrics = ad.response_metrics(adaptive) if comparison is None else comparison.adaptive
        cycle = ad.friction_limit_cycle(adaptive, metrics)
        about = {"name": sc.name, "based_on": preset, "changed": [k.replace("_", "-") for k in changed]}
        if as_json:
            from rfob_cli.io.document import adaptive_document, dumps

            sys.stdout.write(dumps(adaptive_document(adaptive, fixed, comparison, metrics,
                                                     scenario=about, limit_cycle=cycle)) + "\n")
        else:
            from rfob_cli.cli.console import make_console

            from rfob_cli.cli.render import render_adaptive

            render_adaptive(make_console(), adaptive, fixed, comparison, metrics, scenario=about,
                            limit_cycle=cycle)
        ok = metrics.settled and not adaptive.diverged
        return EXIT_OK if ok else EXIT_FINDING

    _run(body, _adapt_error_text)


def _fraction_progress(advance: Callable[[int], None]) -> Callable[[int, int], None]:
    """Adapt a (done, total) callback to a bar of 100 steps."""
    state = {"shown": 0}

    def report(done: int, total: int) -> None:
        step = int(100 * done / max(total, 1))
        if step > state["shown"]:
            advance(step - state["shown"])
            state["shown"] = step

    return report


# ---------------------------------------------------------------------------
# analysis: stability, sensitivity, sweep


def _floats(option: str, text: str) -> list[float]:
    """A comma-separated list of numbers (``100,250,500``)."""
    from rfob_cli.errors import ParameterError

    try:
        values = [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ParameterError(option, f"expected numbers separated by commas, got {text!r}") from None
    if not values:
        raise ParameterError(option, f"expected at least one number, got {text!r}")
    return values


_PLANT_ENV_KEYS = {"env", "mass", "thrust", "gv", "d_env", "k_env"}
# keys of `rfob stability --config FILE.toml` (its options without --)
_STABILITY_KEYS = _PLANT_ENV_KEYS | {"alpha", "beta", "g_dob", "g_rfob", "c_f", "objective", "min_damping", "ts",
                                     "delay", "discretization"}


@app.command()
def stability(
    env: EnvOpt = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    d_env: DEnvOpt = None,
    k_env: KEnvOpt = None,
    alpha: Annotated[Optional[float], typer.Option("--alpha", help="Nominal-inertia ratio alpha. [default: 1]")] = None,
    beta: Annotated[Optional[float], typer.Option("--beta", help="Identified-inertia ratio beta. [default: alpha]")] = None,
    g_dob: Annotated[
        Optional[float], typer.Option("--g-dob", help="DOB cut-off g_DOB [rad/s]. [default: the `rfob design` loop]")
    ] = None,
    g_rfob: Annotated[Optional[float], typer.Option("--g-rfob", help="RFOB cut-off [rad/s]. [default: g_DOB]")] = None,
    c_f: Annotated[
        Optional[float], typer.Option("--c-f", help="Force gain C_f [1/kg] for the gain margin. [default: the design's]")
    ] = None,
    ideal_velocity: Annotated[
        bool, typer.Option("--ideal-velocity", help="Leave the velocity filter out: the paper's eqs. (8)-(10).")
    ] = False,
    vary: Annotated[
        Optional[str],
        typer.Option("--vary", help="Locus against alpha, beta, g-rfob, g-dob, k-env or d-env (at fixed C_f)."),
    ] = None,
    vary_range: Annotated[
        Optional[str], typer.Option("--range", help="LO:HI of the varied parameter (log-spaced). [default: x0.1 to x10]")
    ] = None,
    points: Annotated[int, typer.Option("--points", help="Points of the locus.")] = 200,
    plot: Annotated[Optional[str], _out_option("--plot", help="Write the root locus to this PNG, and Bode and Nyquist of the loop to PLOT_frequency.png.")] = None,
    ts: Annotated[Optional[float], typer.Option("--ts", help="Sample time of the sampled loop [s]. [default: 0.0001]")] = None,
    delay: DelayOpt = None,
    discretization: DiscretizationOpt = None,
    ideal: Annotated[
        bool, typer.Option("--ideal", help="Exit code from the paper's continuous loop, not the sampled loop.")
    ] = False,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Critical force gain, gain margin, RHP zeros and root loci of the loop as given (Sec. III), and the
    sampled loop as implemented (ZOH plant, discretised filters, computation delay) with its margins.

    Exit code 0: stable (the sampled loop; with --ideal the continuous one) at the given (or designed)
    C_f; 1: unstable; 2: bad input.
    """

    def body() -> int:
        import numpy as np

        import rfob_cli as stab

        # the options, as merged with --config (flags override the file)
        nonlocal alpha, beta, g_dob, g_rfob, c_f, objective, min_damping, ts, delay, discretization
        merged = _merge(dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env, alpha=alpha,
                             beta=beta, g_dob=g_dob, g_rfob=g_rfob, c_f=c_f, objective=objective,
                             min_damping=min_damping, ts=ts, delay=delay, discretization=discretization),
                        config, _STABILITY_KEYS, _PLANT_ENV_KEYS)
        params = {k: merged[k] for k in _PLANT_ENV_KEYS if k in merged}
        alpha, beta, g_dob, g_rfob, c_f, objective, min_damping, ts, delay, discretization = (
            merged.get(k) for k in ("alpha", "beta", "g_dob", "g_rfob", "c_f", "objective", "min_damping",
                                    "ts", "delay", "discretization"))
        a = 1.0 if alpha is None else alpha
        if g_dob is None:
            chosen = {k: v for k, v in dict(objective=objective, min_damping=min_damping).items() if v is not None}
            # designed as `rfob design` designs for the drive (the floor raised where it cannot run it)
            designed = stab.design_to_run(_implementation_changes(ts, discretization, delay), raise_floor=not ideal,
                                          **params, alpha=a, **chosen)
            _say_raised_floor(stab, designed)
            if not designed.feasible:
                _fail(f"--g-dob: not given and no feasible design to take it from: {designed.reason}", EXIT_FINDING)
            base = designed.loop
            inp = stab.make_loop_inputs(
                params["env"], **{k: v for k, v in params.items() if k != "env"}, alpha=a, beta=beta,
                g_dob=base.g_dob_rad_s, g_rfob=g_rfob, c_f=base.c_f_per_kg if c_f is None else c_f,
                ideal_velocity=ideal_velocity,
            )
        else:
            inp = stab.make_loop_inputs(
                params["env"], **{k: v for k, v in params.items() if k != "env"}, alpha=a, beta=beta,
                g_dob=g_dob, g_rfob=g_rfob, c_f=c_f, ideal_velocity=ideal_velocity,
            )
        report = stab.stability(inp)
        sampled = margins = None
        if report.loop is not None and report.c_f is not None:
            impl = _implementation(report.loop, ts, discretization, delay)
            sampled = stab.sampled_loop(impl, ideal_velocity=ideal_velocity)
            margins = stab.continuous_margins(impl, ideal_velocity=ideal_velocity)
        elif any(v is not None for v in (ts, delay, discretization)):
            _fail("--ts/--delay/--discretization: the sampled loop needs a C_f (give --c-f with --g-dob)")
        if ideal or sampled is None:
            verdict, unstable_reason = report.stable, "unstable at the given C_f"
        else:
            verdict = sampled.stable
            unstable_reason = (f"the sampled loop (Ts = {sampled.sample_time_s:g} s, delay "
                               f"{sampled.loop.delay_samples}) is unstable: spectral radius "
                               f"{sampled.spectral_radius:.6g}")
        locus = None
        if vary is not None:
            name = vary.replace("-", "_")
            if name not in stab.LOCUS_PARAMETERS:
                _fail(f"--vary: must be one of {', '.join(p.replace('_', '-') for p in stab.LOCUS_PARAMETERS)}, "
                      f"got {vary!r}")
            if isinstance(points, bool) or not 2 <= points <= 100_000:
                _fail(f"--points: must be an integer in [2, 100000], got {points}")
            lohi = _parse_range("range", vary_range, positive=True)
            if lohi is None:
                center = getattr(inp, name)
                if not center:
                    _fail(f"--vary {vary}: the loop has no {vary} here; give --range LO:HI")
                lohi = (center / 10.0, center * 10.0)
            locus = stab.parameter_locus(inp, name, np.geomspace(lohi[0], lohi[1], points))
        if plot is not None:
            from rfob_cli.plots import analysis as plotting

            if locus is not None:
                plotting.plot_parameter_locus(locus, plot, report=report)
            else:
                plotting.plot_root_locus(report, plot)
                # Bode and Nyquist of the same loop beside it: PLOT with the suffix _frequency
                from pathlib import Path as _Path

                p = _Path(plot)
                bode = p.with_name(p.stem + "_frequency" + (p.suffix or ".png"))
                plotting.plot_frequency_response(stab.frequency_response(report.loop if sampled is None
                                                                           else sampled.loop), bode)
                if not as_json:
                    typer.echo(f"wrote {bode} (Bode and Nyquist)")
        if as_json:
            from rfob_cli.io.document import document, dumps, to_jsonable

            data = to_jsonable(report, ("loop", "inputs"))
            data["parameter_locus"] = None if locus is None else to_jsonable(locus)
            data["verdict_model"] = "continuous" if ideal or sampled is None else "sampled"
            data["sampled_loop"] = None if sampled is None else sampled.as_dict()
            data["margins_continuous"] = None if margins is None else margins.as_dict()
            doc = document("stability", ok=verdict is not False,
                           reasons=[unstable_reason] if verdict is False else [],
                           loop=report.loop if sampled is None else sampled.loop, result=data)
            sys.stdout.write(dumps(doc) + "\n")
        else:
            from rfob_cli.cli.console import make_console

            from rfob_cli.cli.render import render_stability

            render_stability(make_console(), report, locus, sampled=sampled, margins=margins,
                             ideal=ideal)
        return EXIT_FINDING if verdict is False else EXIT_OK

    _run(body)


@app.command()
def sensitivity(
    alpha: Annotated[Optional[float], typer.Option("--alpha", help="Nominal-inertia ratio alpha. [default: 1]")] = None,
    g_dob: Annotated[
        Optional[str], typer.Option("--g-dob", help="DOB cut-off g_DOB [rad/s]; a comma-separated list draws several "
                                    "(Fig. 2). [default: 500]")
    ] = None,
    gv: GvOpt = None,
    ideal_velocity: Annotated[bool, typer.Option("--ideal-velocity", help="g_v infinite: eq. (1).")] = False,
    plot: Annotated[Optional[str], _out_option("--plot", help="Write the Bode magnitude plot (Fig. 2) to this PNG.")] = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """DOB sensitivity and co-sensitivity, eqs. (2)-(5): peaks, bandwidth, xi, bound (5).

    Exit code 0: (5) holds for every g_DOB given; 1: it does not; 2: bad input.
    """

    def body() -> int:
        from rfob_cli import limited
        from rfob_cli import sensitivity as sensitivity_family

        merged = _merge(dict(alpha=alpha, g_dob=g_dob, gv=gv), config, {"alpha", "g_dob", "gv"}, {"gv"},
                        either=frozenset({"g_dob"}))
        alpha_, gv_ = merged.get("alpha", 1.0), merged["gv"]
        g_dob_ = str(merged.get("g_dob", "500"))
        values = [limited("alpha", alpha_) * limited("g_dob", g) for g in _floats("g_dob", g_dob_)]
        if not ideal_velocity:
            limited("gv", gv_)
        results = sensitivity_family(values, alpha=alpha_, gv=None if ideal_velocity else gv_)
        if plot is not None:
            from rfob_cli.plots.analysis import plot_sensitivity

            plot_sensitivity(results, plot)
        if as_json:
            from rfob_cli.io.document import document, dumps, to_jsonable

            summaries = [{k: v for k, v in to_jsonable(r).items()
                          if k not in ("frequencies", "sensitivity_db", "cosensitivity_db")} for r in results]
            ok = all(r.bound_5_holds for r in results)
            doc = document("sensitivity", ok=ok, reasons=[] if ok else ["bound (5) alpha g_DOB <= g_v/2 not met"],
                           result={"results": summaries})
            sys.stdout.write(dumps(doc) + "\n")
        else:
            from rfob_cli.cli.console import make_console

            from rfob_cli.cli.render import render_sensitivity

            render_sensitivity(make_console(), results)
        return EXIT_OK if all(r.bound_5_holds for r in results) else EXIT_FINDING

    _run(body)


@app.command()
def sweep(
    env: EnvOpt = None,
    k_env: Annotated[
        Optional[str], typer.Option("--k-env", help="K_env [N/m]: LO:HI to sweep (log-spaced), or one value held fixed.")
    ] = None,
    d_env: Annotated[
        Optional[str], typer.Option("--d-env", help="D_env [N s/m]: LO:HI to sweep (log-spaced), or one value held fixed.")
    ] = None,
    points: Annotated[Optional[int], typer.Option("--points", help="Number of environments. [default: 200]")] = None,
    mass: MassOpt = None,
    thrust: ThrustOpt = None,
    gv: GvOpt = None,
    alpha: Annotated[Optional[float], typer.Option("--alpha", help="alpha splitting alpha*g into g. [default: 1]")] = None,
    xi: Annotated[Optional[float], typer.Option("--xi", help="Fixed xi (else the design rule at each point).")] = None,
    eta: Annotated[Optional[float], typer.Option("--eta", help="Fixed eta.")] = None,
    gamma: Annotated[Optional[float], typer.Option("--gamma", help="Fixed gamma (damping).")] = None,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    settling_time: SettlingTimeOpt = None,
    bandwidth: BandwidthOpt = None,
    velocity_filter: Annotated[
        bool, typer.Option("--velocity-filter", help="Also the full-loop poles with g_v (slow for big sweeps).")
    ] = False,
    ts: Annotated[Optional[float], typer.Option(
        "--ts", help="Sample time of the drive whose sampled loop judges the designs [s]. [default: 0.0001]")] = None,
    delay: Annotated[Optional[int], typer.Option("--delay", help=(
        "Computation delay of the drive [samples, 0-8]. [default: 0]"))] = None,
    discretization: Annotated[Optional[str], typer.Option("--discretization", help=(
        "The drive's filter discretisation: zoh, tustin, backward-euler or forward-euler for all three "
        "filters, or per filter as velocity=M,dob=M,rfob=M (the rest zoh). [default: zoh]"))] = None,
    ideal: Annotated[bool, typer.Option("--ideal", help=(
        "The paper's verdict: the exit code follows the design constraints only, the sampled loop is not "
        "judged."))] = False,
    csv: Annotated[Optional[str], _out_option("--csv", help="Write one row per environment to this CSV.")] = None,
    plot: Annotated[Optional[str], _out_option("--plot", help="Write design parameters and poles against the environment (Fig. 8).")] = None,
    scheduler: SchedulerOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """The design of `rfob design` over a range of environments (Fig. 8), vectorised.

    Exit code 0: every point feasible and, at the points judged (up to 200 evenly spaced), a sampled
    loop the drive can run (with --ideal: every point feasible); 1: some point infeasible or not
    runnable; 2: bad input.
    """

    def body() -> int:
        import numpy as np

        import rfob_cli as sw

        # the drive's settings, refused before the sweep runs (the sampled loop's sample-time range too)
        changes = sw.drive_settings(_implementation_changes(ts, discretization, delay))

        # the options, as merged with --config (flags override the file; k-env/d-env: a number or "LO:HI")
        nonlocal env, k_env, d_env, points, mass, thrust, gv, alpha, xi, eta, gamma, objective, min_damping, \
            settling_time, bandwidth
        given = dict(env=env, k_env=k_env, d_env=d_env, points=points, mass=mass, thrust=thrust, gv=gv,
                     alpha=alpha, xi=xi, eta=eta, gamma=gamma, objective=objective, min_damping=min_damping,
                     settling_time=settling_time, bandwidth=bandwidth)
        merged = _merge(given, config, set(given), set(), either=frozenset({"k_env", "d_env"}))
        env, points, mass, thrust, gv, alpha, xi, eta, gamma, objective, min_damping, settling_time, bandwidth = (
            merged.get(k) for k in ("env", "points", "mass", "thrust", "gv", "alpha", "xi", "eta", "gamma",
                                    "objective", "min_damping", "settling_time", "bandwidth"))
        k_env, d_env = (None if merged.get(k) is None else str(merged[k]) for k in ("k_env", "d_env"))
        points = 200 if points is None else points
        alpha = 1.0 if alpha is None else alpha
        environment = env or DEFAULTS["env"]
        k_range = _parse_range("k_env", k_env, positive=True) if k_env and ":" in k_env else None
        d_range = _parse_range("d_env", d_env, positive=True) if d_env and ":" in d_env else None
        if k_range and d_range:
            _fail("--k-env and --d-env: sweep one of them (LO:HI), hold the other at one value")
        k_fixed = k_env is not None and k_range is None
        d_fixed = d_env is not None and d_range is None
        if environment == "damping" and (k_env is not None):
            _fail("--k-env: the damping environment has no stiffness; sweep --d-env LO:HI")
        if environment == "stiff" and (d_env is not None):
            _fail("--d-env: the stiff environment has no damping; sweep --k-env LO:HI")
        if environment == "damping" and d_fixed:
            _fail(f"{_where('d_env')}: a single value leaves nothing to sweep; give LO:HI")
        if environment == "stiff" and k_fixed:
            _fail(f"{_where('k_env')}: a single value leaves nothing to sweep; give LO:HI")
        # stiff-damping: sweep K unless D is given as a range or K as one value
        if environment == "damping" or d_range is not None or k_fixed:
            variable, lohi = "d_env", d_range or (1e-3, 1e3)
        else:
            variable, lohi = "k_env", k_range or (10.0, 1e6)
        if isinstance(points, bool) or not isinstance(points, int) or not 1 <= points <= 10_000_000:
            _fail(f"{_where('points')}: must be an integer in [1, 1e7], got {points!r}")
        values = sw.env_range(lohi[0], lohi[1], points, parameter=variable)
        fixed = {}
        if k_env is not None and k_range is None:
            fixed["k_env"] = _floats("k_env", k_env)[0]
        if d_env is not None and d_range is None:
            fixed["d_env"] = _floats("d_env", d_env)[0]
        plant = {k: v for k, v in dict(mass=mass, thrust=thrust, gv=gv).items() if v is not None}
        # beyond the memory budget the sweep streams (its rows to --csv, the summary kept), unless
        # --json or --plot need the whole of it (then sweep() refuses, naming the budget)
        streamed = not as_json and plot is None and not sw.sweep_fits(
            points, objective=objective, velocity_filter=velocity_filter)
        # ~1.5 M points a second: a bar beyond about a second, on a terminal.
        with _on_cluster(scheduler) as runner, _progress(points, points * 3.5, "designing") as advance:
            chosen = {k: v for k, v in dict(objective=objective, min_damping=min_damping,
                                             settling_time=settling_time, bandwidth=bandwidth).items()
                      if v is not None}
            kw = dict(variable=variable, **plant, **fixed, alpha=alpha, xi=xi, eta=eta, gamma=gamma,
                      velocity_filter=velocity_filter, progress=advance, runner=runner, **chosen)
            if streamed:
                summary = sw.stream_sweep(environment, values, csv=csv, **kw)
            else:
                result = sw.sweep(environment, values, **kw)
        if not streamed:
            summary = sw.sweep_summary(result)
        drive = None
        if not ideal:
            # the designs on the loop the drive runs, at the summary's judged points (streamed or not)
            drive = sw.sweep_on_drive(summary, changes)
            if not streamed:
                from dataclasses import replace

                result = replace(result, drive=drive)
        if not streamed and csv is not None:
            sw.write_sweep_csv(result, csv)
        if plot is not None:
            from rfob_cli.plots.analysis import plot_sweep

            plot_sweep(result, plot)
        runs = drive is None or drive.runnable
        if as_json:
            from rfob_cli.io.document import document, write_document

            feasible = bool(np.all(result.feasible))
            reasons = ([] if feasible else ["some environments have no feasible design"]) + \
                ([] if runs else [_sweep_drive_text(drive, summary.inputs, min_damping)])
            doc = document("sweep", ok=feasible and runs, reasons=reasons, result=result, defer_arrays=True)
            # the arrays in chunks (memory bounded in --points), their numbers by the C kernel
            write_document(doc, sys.stdout, format_rows=sw.json_number_rows)
            return EXIT_OK if feasible and runs else EXIT_FINDING
        from rfob_cli.cli.console import make_console

        from rfob_cli.cli.render import render_sweep, render_sweep_drive

        console = make_console()
        render_sweep(console, summary)
        if drive is not None:
            render_sweep_drive(console, drive,
                               None if runs else _sweep_drive_text(drive, summary.inputs, min_damping))
        return EXIT_OK if summary.all_feasible and runs else EXIT_FINDING

    _run(body, _sweep_error_text)


def _sweep_drive_text(drive: Any, inputs: Any, floor: Optional[float]) -> str:
    """Where the drive cannot run a sweep's designs, and what may help (JSON reason and text line), as
    ``rfob design``'s verdict says it: a floor only for an objective's designs, and where the floor is
    not given (``floor`` None) what ``rfob_cli.design_to_run`` does at such a point (no floor tried at
    ``g_v Ts >= pi`` or with every free parameter given)."""
    import math

    from rfob_cli.cli.render import sweep_drive_settings
    from rfob_cli.io.text import fmt

    objective, gv = inputs.objective.name, inputs.gv
    fixed = inputs.xi is not None and inputs.gamma is not None  # damping's two choices (stiff: k stays free)
    name, unit = ("K_env", "N/m") if drive.variable == "k_env" else ("D_env", "N s/m")
    # the unstable points as runs of neighbouring rows judged (a range: every judged row in it unstable;
    # a row without a design between two unstable ones ends the run)
    position = {i: q for q, i in enumerate(drive.judged_index)}
    runs: list[list[float]] = []
    last = None
    for i, value in zip(drive.unstable_index, drive.unstable_values):
        if last is not None and position[i] == position[last] + 1:
            runs[-1][1] = value
        else:
            runs.append([value, value])
        last = i
    spans = [fmt(a) if a == b else f"{fmt(a)}-{fmt(b)}" for a, b in runs]
    more = len(spans) - 3
    where = ", ".join(spans[:3]) + (f" and {more} more range{'s' if more > 1 else ''}" if more > 0 else "")
    n, m, judged = len(drive.unstable_index), len(drive.checked_index), len(drive.judged_index)
    of = f"{m} point{'s' if m > 1 else ''}"
    if m < judged:
        of += f" with a design of the {judged} judged"
    if not drive.every_point_judged:
        of += f" (of {drive.points}, evenly spaced)"
    other = "a shorter --ts, another --discretization or environment model may help"
    if objective == "paper":
        helps = other
    elif floor is not None:  # the floor given: a higher one, below 1, may help
        helps = ("a higher --min-damping, " if floor < 0.9 else "") + other
    elif gv * drive.sample_time_s >= math.pi:
        helps = f"g_v Ts = {gv * drive.sample_time_s:.3g} >= pi: no damping floor helps; " + other
    elif fixed:  # every free parameter given: the floor chooses nothing
        helps = other
    else:
        helps = ("rfob design at such a point tries damping floors of 0.5-0.9 (--min-damping not given) and "
                 "says whether one lets the drive run it; " + other)
    return (f"the drive cannot run the sampled loop ({sweep_drive_settings(drive)}) at {n} of the {of}, "
            f"{name} = {where} {unit} ({helps}; --ideal for the paper's verdict)")


def _sweep_error_text(exc: RfobError) -> str:
    # sweep() is given the values; the user gave their number.  Its errors on "values": the memory budget
    # of the whole sweep (--json, --plot; --csv alone streams) and that of the replaced designs (streamed too)
    if getattr(exc, "parameter", None) == "values":
        detail = exc.detail  # type: ignore[attr-defined]
        hint = "" if "kept one by one" in detail else "; --json and --plot need the whole sweep in memory, --csv alone streams"
        return f"--points: {detail}{hint}"
    return _error_text(exc)


# ---------------------------------------------------------------------------
# identify

# IdentificationOptions fields -> the identify options that set them.
_IDENTIFY_OPTIONS = {
    "thrust_n_per_a": "--thrust", "nominal_mass_kg": "--nominal-mass", "gv_rad_s": "--gv",
    "g_rfob_rad_s": "--g-rfob", "forgetting_free": "--forgetting", "forgetting_contact": "--forgetting",
    "projection": "--projection", "mass_bounds_kg": "--mass-bounds",
    "viscous_bounds_n_s_per_m": "--viscous-bounds", "coulomb_bounds_n": "--coulomb-bounds",
    "damping_bounds_n_s_per_m": "--damping-bounds", "stiffness_bounds_n_per_m": "--stiffness-bounds",
    "contact_threshold_n": "--contact-threshold", "alpha": "--alpha", "current_hold": "--current-hold",
    "contact_after_s": "--contact-after",
}


def _identification_options(**fields: Any) -> Any:
    from rfob_cli import IdentificationOptions
    from rfob_cli.errors import ParameterError

    try:
        return IdentificationOptions(**fields)
    except ParameterError as exc:
        option = _IDENTIFY_OPTIONS.get(exc.parameter)
        if option is None:
            raise
        raise ParameterError(option[2:].replace("-", "_"), exc.detail) from None


# keys of `rfob identify --config FILE.toml` (the options without --)
_IDENTIFY_KEYS = {"thrust", "nominal_mass", "gv", "g_rfob", "forgetting", "projection", "contact_threshold",
                  "current_hold", "alpha", "contact_after", "columns", "time_unit", "position_unit", "current_unit", "force_unit",
                  "counts_per_m", "coulomb_velocity"}


def _identify_settings(given: dict[str, Any], config: Optional[Path], design_file: Optional[Path]) -> dict[str, Any]:
    """The identify options: flags over ``--config`` over ``--design FILE``; K_Fn and M_mn have no default.

    Table I's 0.5 N/A and 0.025 kg, taken silently, rescale every estimate by K_Fn/K_F (on a 12 N/A motor
    K_env came out 24x too small): the two must be given, and the message says where they can come from.
    """
    merged: dict[str, Any] = {}
    if design_file is not None:
        from rfob_cli import read_design_file

        loop = read_design_file(design_file, "--design")
        merged.update(thrust=loop.thrust_n_per_a, nominal_mass=loop.nominal_mass_kg, gv=loop.g_v_rad_s)
    if config is not None:
        from rfob_cli.io.toml import load_config

        spellings: dict[str, str] = {}
        merged.update(load_config(config, _IDENTIFY_KEYS, spellings))
        _FROM_FILE.update({k: f"--config: key {key!r} in {config}" for k, key in spellings.items()
                           if given.get(k) is None})
    merged.update({k: v for k, v in given.items() if v is not None})
    missing = [k for k in ("thrust", "nominal_mass") if merged.get(k) is None]
    if missing:
        names = " and ".join(_option_name(k) for k in missing)
        what = {"thrust": "the nominal thrust coefficient K_Fn [N/A] the controller used (u = K_Fn I)",
                "nominal_mass": "the DOB nominal mass M_mn [kg] of the logged run"}
        _fail(f"{names}: required, no default: {'; '.join(what[k] for k in missing)} -- every estimate "
              "scales with K_Fn; give it as an option, in --config FILE.toml or with --design FILE.json "
              "(a document of rfob design --json)")
    defaults = {"gv": TABLE_I.g_v_rad_s, "g_rfob": 500.0, "forgetting": 0.9999, "projection": "conditional",
                "current_hold": "zoh", "alpha": 1.0, "contact_threshold": None, "contact_after": None, "columns": None,
                "time_unit": None, "position_unit": None, "current_unit": None, "force_unit": None,
                "counts_per_m": None, "coulomb_velocity": None}
    return {**defaults, **merged}


def _identify_design_file(design: Optional[Path], deprecated: Optional[Path]) -> Optional[Path]:
    """identify's ``--design FILE`` (as simulate and export); ``--design-file``, its old spelling, still
    works with a warning.  ``--design`` was a flag that ran the design: a value that looks like an option
    (``--design --json``) says what it is now."""
    if design is not None and str(design).startswith("-"):
        _fail(f"--design: takes the design file FILE.json (as simulate and export), got {str(design)!r}; "
              "to run `rfob design` on the estimates use --redesign")
    if deprecated is not None:
        if design is not None:
            _fail("--design-file: the old spelling of --design FILE; give one of them")
        _warn_later("rfob: warning: --design-file is deprecated: use --design FILE (as simulate and export)")
        return deprecated
    return design


@app.command()
def identify(
    log: Annotated[Path, typer.Argument(help="CSV log: columns t [s], x [m], current [A]; optional phase, force [N].")],
    thrust: Annotated[
        Optional[float],
        typer.Option("--thrust", help="Nominal thrust coefficient K_Fn [N/A] of the logged run (u = K_Fn I). "
                     "Required (here, in --config or from --design FILE)."),
    ] = None,
    nominal_mass: Annotated[
        Optional[float],
        typer.Option("--nominal-mass", help="DOB nominal mass M_mn [kg] of the logged run. "
                     "Required (here, in --config or from --design FILE)."),
    ] = None,
    calibrated_thrust: Annotated[
        bool,
        typer.Option("--calibrated-thrust", help="--thrust is the motor's measured K_F (K_Fn = K_F): report the "
                     "estimates as physical values; without it they are in units of K_Fn (physical = value * K_F/K_Fn)."),
    ] = False,
    design_file: Annotated[
        Optional[Path],
        typer.Option("--design", help="JSON written by `rfob design --json` (as simulate and export): the logged "
                     "run's K_Fn, M_mn and g_v."),
    ] = None,
    design_file_old: Annotated[
        Optional[Path], typer.Option("--design-file", hidden=True, help="Deprecated spelling of --design FILE.")
    ] = None,
    config: Annotated[
        Optional[Path],
        typer.Option("--config", help="TOML file with the keys thrust, nominal-mass, gv, g-rfob, forgetting, projection, "
                     "contact-threshold, current-hold, alpha, coulomb-velocity, ...; flags override it, it overrides "
                     "--design FILE."),
    ] = None,
    columns: Annotated[
        Optional[str],
        typer.Option("--columns", help="Which header cell is which column: t=CELL,x=CELL,current=CELL[,force=CELL][,phase=CELL] "
                     "(e.g. t=time_s,x=pos_m,current=i_A); roles not named are found by name."),
    ] = None,
    phase_column: Annotated[
        Optional[str], typer.Option("--phase-column", help="The header cell of the phase labels (same as --columns phase=CELL).")
    ] = None,
    time_unit: Annotated[
        Optional[str], typer.Option("--time-unit", help="Unit of a time column without annotation: s, ms, us, ns. [default: s]")
    ] = None,
    position_unit: Annotated[
        Optional[str],
        typer.Option("--position-unit", help="Unit of a position column without annotation: m, cm, mm, um, nm, counts "
                     "(with --counts-per-m). [default: m]"),
    ] = None,
    current_unit: Annotated[
        Optional[str], typer.Option("--current-unit", help="Unit of a current column without annotation: A, mA, uA. [default: A]")
    ] = None,
    force_unit: Annotated[
        Optional[str], typer.Option("--force-unit", help="Unit of a force column without annotation: N, mN, kN. [default: N]")
    ] = None,
    counts_per_m: Annotated[
        Optional[float], typer.Option("--counts-per-m", help="Encoder counts per metre, for a position in counts.")
    ] = None,
    gv: Annotated[Optional[float], typer.Option("--gv", help="Velocity-filter cut-off g_v [rad/s] (for the implied design). [default: 1000]")] = None,
    g_rfob: Annotated[Optional[float], typer.Option("--g-rfob", help="RFOB cut-off [rad/s] for the accuracy report. [default: 500]")] = None,
    forgetting: Annotated[
        Optional[float],
        typer.Option("--forgetting", help="RLS forgetting factor mu in [0.98, 1], both phases (a memory 1/(1-mu) of at "
                     "least 50 samples). [default: 0.9999]"),
    ] = None,
    projection: Annotated[
        Optional[str], typer.Option("--projection", help="conditional (default), freeze (eq. (44) as printed), clip, or literal.")
    ] = None,
    mass_bounds: Annotated[Optional[str], typer.Option("--mass-bounds", help="Projection bounds LO:HI of M_m [kg].")] = None,
    viscous_bounds: Annotated[Optional[str], typer.Option("--viscous-bounds", help="Bounds LO:HI of k_vsc [N s/m].")] = None,
    coulomb_bounds: Annotated[Optional[str], typer.Option("--coulomb-bounds", help="Bounds LO:HI of k_clmb [N].")] = None,
    damping_bounds: Annotated[Optional[str], typer.Option("--damping-bounds", help="Bounds LO:HI of D_env [N s/m].")] = None,
    stiffness_bounds: Annotated[Optional[str], typer.Option("--stiffness-bounds", help="Bounds LO:HI of K_env [N/m].")] = None,
    contact_threshold: Annotated[
        Optional[float], typer.Option("--contact-threshold", help="Force [N] above which a sample is in contact (no phase column).")
    ] = None,
    contact_after: Annotated[
        Optional[float],
        typer.Option("--contact-after", help="Contact from this log time [s] on, free motion before (overrides a phase "
                     "column and the detection; beyond the log's end: free motion only)."),
    ] = None,
    current_hold: Annotated[
        Optional[str],
        typer.Option("--current-hold", help="zoh (default): the logged current was held over each sample (a sampled "
                     "controller); sampled: it is the instantaneous value at t."),
    ] = None,
    alpha: Annotated[Optional[float], typer.Option("--alpha", help="alpha for the implied design. [default: 1]")] = None,
    run_design: Annotated[bool, typer.Option("--redesign", help="Run `rfob design` on the estimates.")] = False,
    coulomb_velocity: Annotated[Optional[float], typer.Option("--coulomb-velocity", help=(
        "Logged plant: smoothing velocity v_s [m/s] of its Coulomb friction k_clmb tanh(v/v_s) (the regressor of "
        "eq. (42)), in [1e-6, 1]. [default: 0.001]"))] = None,
    objective: ObjectiveOpt = None,
    min_damping: MinDampingOpt = None,
    csv: Annotated[Optional[str], _out_option("--csv", help="Write the estimate traces to this CSV file.")] = None,
    plot: Annotated[Optional[str], _out_option("--plot", help="Write estimate convergence (Fig. 5) to this PNG.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Identify plant (free motion) and environment (contact) from a log, Sec. V.

    Exit code 0: every estimate converged (and, with --redesign, a feasible design);
    1: not converged, not finite or undetermined, or no feasible design; 2: bad input or malformed log.
    """

    def body() -> int:
        from rfob_cli import ParameterError, limited, read_log, unmap_large_blocks_when_freed
        from rfob_cli import identify as run_identify

        design = _identify_design_file(design_file, design_file_old)
        st = _identify_settings(dict(thrust=thrust, nominal_mass=nominal_mass, gv=gv, g_rfob=g_rfob,
                                     coulomb_velocity=coulomb_velocity,
                                     forgetting=forgetting, projection=projection,
                                     contact_threshold=contact_threshold, current_hold=current_hold, alpha=alpha,
                                     contact_after=contact_after, columns=columns, time_unit=time_unit, position_unit=position_unit,
                                     current_unit=current_unit, force_unit=force_unit, counts_per_m=counts_per_m),
                                config, design)
        for option, key in (("thrust", "thrust"), ("nominal_mass", "mass"), ("gv", "gv"), ("g_rfob", "g_rfob")):
            try:
                limited(key, st[option])
            except ParameterError as exc:
                raise ParameterError(option, exc.detail) from None

        options = _identification_options(
            thrust_n_per_a=st["thrust"], nominal_mass_kg=st["nominal_mass"], gv_rad_s=st["gv"],
            g_rfob_rad_s=st["g_rfob"], forgetting_free=st["forgetting"], forgetting_contact=st["forgetting"],
            projection=st["projection"], thrust_calibrated=calibrated_thrust,
            mass_bounds_kg=_parse_range("mass_bounds", mass_bounds),
            viscous_bounds_n_s_per_m=_parse_range("viscous_bounds", viscous_bounds),
            coulomb_bounds_n=_parse_range("coulomb_bounds", coulomb_bounds),
            damping_bounds_n_s_per_m=_parse_range("damping_bounds", damping_bounds),
            stiffness_bounds_n_per_m=_parse_range("stiffness_bounds", stiffness_bounds),
            contact_threshold_n=st["contact_threshold"], alpha=st["alpha"], current_hold=st["current_hold"],
            contact_after_s=st["contact_after"],
            **({} if st["coulomb_velocity"] is None
               else {"coulomb_smoothing_m_per_s": _coulomb_velocity("coulomb_velocity", st["coulomb_velocity"])}),
        )
        from rfob_cli import parse_columns

        roles = parse_columns(st["columns"])
        if phase_column is not None:
            if "phase" in roles and roles["phase"] != phase_column:
                _fail(f"--phase-column: {phase_column!r} contradicts --columns phase={roles['phase']}")
            roles["phase"] = phase_column
        units = {role: st[key] for role, key in (("t", "time_unit"), ("x", "position_unit"),
                                                 ("current", "current_unit"), ("force", "force_unit"))
                 if st[key] is not None}
        unmap_large_blocks_when_freed()  # this command's process: the log's arrays returned when freed
        result = run_identify(read_log(log, columns=roles, units=units, counts_per_m=st["counts_per_m"]), options)
        designed = None
        if run_design and result.design_inputs is not None:
            from rfob_cli import design as do_design

            from dataclasses import replace

            from rfob_cli import make_objective

            inputs = result.design_inputs
            if objective is not None or min_damping is not None:
                inputs = replace(inputs, objective=make_objective(objective or "fast", min_damping=min_damping))
            designed = do_design(inputs)
        from rfob_cli.io.document import dumps, identification_document

        # the verdict in one place: the document's ok sets the exit code, --json or not
        doc = identification_document(result, designed, design_requested=run_design)
        if run_design and designed is None and not as_json:
            _fail("--redesign: the log gives no design inputs (see the warnings)", EXIT_FINDING)
        if csv is not None:
            from rfob_cli.io.csvfiles import write_csv_atomic

            write_csv_atomic(csv, result.traces)
        if plot is not None:
            from rfob_cli.plots.identification import plot_identification

            plot_identification(result, plot)
        if as_json:
            sys.stdout.write(dumps(doc) + "\n")
        else:
            from rfob_cli.cli.console import make_console

            from rfob_cli.cli.render import render_identification

            render_identification(make_console(), result, designed)
        return EXIT_OK if doc["ok"] else EXIT_FINDING

    _run(body)


def _write_traces(path: Path, result: Any, report: Any) -> None:
    """The run's traces (:meth:`SimulationResult.columns`), readable by `rfob identify`."""
    from rfob_cli.io.csvfiles import write_csv_atomic

    write_csv_atomic(path, result.columns(report.model_force_n))


def _samples(settings: Any) -> float:
    """Samples a run will take, for sizing a progress bar; 0 for settings the
    simulation will reject anyway (it validates them and names the option)."""
    try:
        return max(0.0, float(settings.duration_s) / float(settings.sample_time_s))
    except (TypeError, ValueError, ZeroDivisionError):
        return 0.0


def _with_elapsed_bar(samples: float, run: Callable[[], Any]) -> Any:
    """Run one long simulation with a time-based progress bar (terminal only).

    The kernel is a single C call that cannot report progress, so it runs in
    a worker thread (ctypes releases the GIL) while the bar advances with the
    time the run is expected to take (about 5 M samples a second at 10
    sub-steps), held below 100 % until it is done.
    """
    expected = samples / 5e6
    if not sys.stderr.isatty() or expected < 1.0:
        return run()
    import threading
    import time

    from rich.console import Console
    from rich.progress import Progress

    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["result"] = run()
        except BaseException as exc:  # re-raised in the main thread
            box["error"] = exc

    worker = threading.Thread(target=target, daemon=True)
    start = time.perf_counter()
    with Progress(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("simulating", total=100)
        worker.start()
        while worker.is_alive():
            worker.join(0.1)
            bar.update(task, completed=min(99.0, 100.0 * (time.perf_counter() - start) / expected))
    if "error" in box:
        raise box["error"]
    return box["result"]


class _progress:
    """A rich progress bar on stderr for long batches, only on a terminal."""

    def __init__(self, total: int, samples: float, label: str = "simulating") -> None:
        # ~5 M samples a second on one core: show a bar beyond about a second.
        self.enabled = sys.stderr.isatty() and samples > 5e6
        self.total = total
        self.label = label
        self.bar: Any = None

    def __enter__(self) -> Callable[[int], None] | None:
        if not self.enabled:
            return None
        from rich.console import Console
        from rich.progress import Progress

        self.bar = Progress(console=Console(stderr=True), transient=True)
        self.bar.start()
        task = self.bar.add_task(self.label, total=self.total)
        return lambda n: self.bar.advance(task, n)

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()


class _on_cluster:
    """``--scheduler ADDRESS``: a runner on that Dask cluster (None without one), its client closed at the end."""

    def __init__(self, address: Optional[str]) -> None:
        self.address = address
        self.client: Any = None

    def __enter__(self) -> Any:
        if self.address is None:
            return None
        import rfob_cli as api  # connect_scheduler imports dask: only with --scheduler

        self.client = api.connect_scheduler(self.address)
        return api.cluster_runner(self.client)

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()


def _single_command_app(argv: list[str]) -> tuple[typer.Typer, list[str], str] | None:
    """A Typer app holding only the command being run.

    Typer converts every registered command's signature into click options
    when it starts; building just the one that runs saves that start-up
    time (about 12 ms here for the full app).  ``rfob``, ``rfob --help`` and
    unknown commands use the full app.
    """
    if not argv or argv[0].startswith("-"):
        return None
    for info in app.registered_commands:
        name = info.name or info.callback.__name__.replace("_", "-")  # type: ignore[union-attr]
        if name == argv[0]:
            # typer reads the signature twice and would evaluate each string annotation (this module's
            # `from __future__ import annotations`) twice, an eval and a compile each: resolved once here
            import typing

            fn = info.callback
            fn.__annotations__ = typing.get_type_hints(fn, include_extras=True)  # type: ignore[union-attr]
            sub = typer.Typer(add_completion=False, rich_markup_mode=None, pretty_exceptions_enable=False)
            sub.command(name=name, help=info.help)(info.callback)  # type: ignore[arg-type]
            return sub, argv[1:], f"rfob {name}"
    return None


_SIGNAL_WORDS = {"SIGINT": "interrupted", "SIGTERM": "terminated"}


def _on_signal(signum: int, frame: Any) -> None:
    """SIGINT/SIGTERM: remove temporary files, say so in one line, exit 128 + signal.

    Python runs this in the main thread between two bytecodes, so at most
    one kernel chunk (simulation.kernel) or one blocking system call after
    the signal arrives.  It exits with :func:`os._exit`: unwinding would wait
    for worker threads (a Monte Carlo pool) to finish their batches.
    """
    import os
    import signal

    files = sys.modules.get("rfob_cli.io.files")  # not imported: no file is being written
    if files is not None:
        if files.defer_signal(signum):  # targets being replaced: raised again once all are
            return
        files.remove_temporaries()
    cluster = sys.modules.get("rfob_cli.simulation.distributed")  # a campaign on a Dask cluster: cancel its futures
    if cluster is not None:
        cluster.cancel_all()
    name = signal.Signals(signum).name
    line = f"rfob: {_SIGNAL_WORDS.get(name, 'stopped')} ({name})\n"
    try:
        if sys.stderr is not None and sys.stderr.isatty():
            line = "\r\x1b[2K\x1b[?25h" + line  # clear a progress bar, show the cursor again
        os.write(2, line.encode())
    except OSError:
        pass
    os._exit(128 + signum)


def _install_signal_handlers() -> None:
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        # an ignored signal (nohup, a background job's SIGINT) stays ignored
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, _on_signal)


def main() -> None:
    """Console-script entry point: usage errors become one line and exit 2;
    SIGINT and SIGTERM one line and exit 130 and 143 (:func:`_on_signal`)."""
    _install_signal_handlers()
    _DEFERRED.clear()
    argv = sys.argv[1:]
    single = _single_command_app(argv)
    try:
        if single is not None:
            sub, args, prog = single
            code = sub(args=args, prog_name=prog, standalone_mode=False)
        else:
            code = app(args=argv, prog_name="rfob", standalone_mode=False)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("rfob: aborted", err=True)
        sys.exit(130)
    except typer.TyperException as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":
            exc.show()  # type: ignore[attr-defined]  # prints the help
            sys.exit(EXIT_BAD_INPUT)
        # Bad option value, unknown option, missing argument: one line.
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        hint = getattr(exc, "param_hint", None) or _param_name(exc)
        prefix = f"{hint}: " if hint and hint not in message else ""
        if argv[:1] == ["identify"] and "'--design' requires an argument" in message:  # the old flag
            message += " (the design file, as simulate and export; to run `rfob design` on the estimates use --redesign)"
        _say(f"rfob: error: {prefix}{message}")
        sys.exit(EXIT_BAD_INPUT)
    sys.exit(code if isinstance(code, int) else EXIT_OK)


def run() -> None:
    """The ``rfob`` console script and ``python -m rfob_cli``: :func:`main`, then a quick exit.

    Once a command has finished, tearing the interpreter down (freeing every
    module and object, a last garbage collection) is about 55 M instructions,
    7 % of ``rfob design`` (callgrind).  So the exit handlers run and the
    standard streams are flushed as at a normal exit, and the process then
    ends with :func:`os._exit`, skipping only that teardown.  Every file this
    tool writes is closed before its command returns (:mod:`rfob_cli.io.files`).
    The normal exit is kept wherever teardown or the return can matter
    (:func:`_normal_exit_needed`).
    """
    try:
        main()
        code: object = EXIT_OK
    except SystemExit as exc:
        code = exc.code
    _quick_exit(code)


def _normal_exit_needed(code: object) -> bool:
    """Whether this process must end by the interpreter's normal exit: a status that is not a
    number; a thread still running, or a thread or process pool that joins its workers at exit; a
    profiler, tracer, coverage or debugger that reports when the program returns (``python -m
    cProfile -m rfob_cli``); a caller that runs this module and continues (runpy, IPython's
    ``%run``: the process's ``__main__`` is not the console script or ``rfob_cli.__main__``)."""
    import atexit
    import threading

    monitoring = getattr(sys, "monitoring", None)  # Python 3.12+: coverage's tracer
    watched = monitoring is not None and any(monitoring.get_tool(i) is not None for i in range(6))
    entry = getattr(sys.modules.get("__main__"), "run", None)
    return (not isinstance(code, int) or not hasattr(atexit, "_run_exitfuncs") or threading.active_count() > 1
            or "concurrent.futures.thread" in sys.modules or "multiprocessing" in sys.modules
            or sys.gettrace() is not None or sys.getprofile() is not None or watched or bool(sys.flags.inspect)
            or "pdb" in sys.modules or entry is not run)


def _quick_exit(code: object) -> NoReturn:
    import atexit
    import os

    code = EXIT_OK if code is None else code
    if _normal_exit_needed(code):
        sys.exit(code)
    atexit._run_exitfuncs()
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):  # a closed pipe: Python's own exit reports it
        sys.exit(code)
    os._exit(code)  # type: ignore[arg-type]  # an int: _normal_exit_needed


def _param_name(exc: Exception) -> str | None:
    param = getattr(exc, "param", None)
    opts = getattr(param, "opts", None)
    return opts[0] if opts else None
