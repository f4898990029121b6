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
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)

# Built-in defaults: Table I and Fig. 7 of the paper.
DEFAULTS: dict[str, Any] = {
    "env": "stiff-damping",
    "mass": 0.025,
    "thrust": 0.5,
    "gv": 1000.0,
    "d_env": 2.0,
    "k_env": 6500.0,
    "alpha": 1.0,
}

EnvOpt = Annotated[
    Optional[str],
    typer.Option("--env", help="Environment model: damping, stiff or stiff-damping. [default: stiff-damping]"),
]
MassOpt = Annotated[Optional[float], typer.Option("--mass", help="Motor mass M_m [kg]. [default: 0.025]")]
ThrustOpt = Annotated[
    Optional[float], typer.Option("--thrust", help="Thrust coefficient K_F [N/A]; K_Fn = K_F. [default: 0.5]")
]
GvOpt = Annotated[
    Optional[float], typer.Option("--gv", help="Velocity-filter cut-off g_v [rad/s]. [default: 1000]")
]
DEnvOpt = Annotated[
    Optional[float], typer.Option("--d-env", help="Environment damping D_env [N s/m]. [default: 2]")
]
KEnvOpt = Annotated[
    Optional[float], typer.Option("--k-env", help="Environment stiffness K_env [N/m]. [default: 6500]")
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout, nothing else.")]
ConfigOpt = Annotated[
    Optional[Path],
    typer.Option("--config", help="TOML file with the same keys as the options; flags override it."),
]


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    typer.echo(f"rfob: error: {message}", err=True)
    raise typer.Exit(code)


def _option_name(parameter: str) -> str:
    return "--" + parameter.replace("_", "-")


def _error_text(exc: RfobError) -> str:
    parameter = getattr(exc, "parameter", None)
    if parameter is not None:
        return f"{_option_name(parameter)}: {exc.detail}"  # type: ignore[attr-defined]
    return str(exc)


def _merge(
    given: dict[str, Any], config: Optional[Path], allowed: set[str], defaults: set[str]
) -> dict[str, Any]:
    """Flags override the config file, which overrides the built-in defaults."""
    merged = {k: v for k, v in DEFAULTS.items() if k in defaults}
    if config is not None:
        from rfob_cli.config import load_config  # tomllib only when asked for

        merged.update(load_config(config, allowed))
    merged.update({k: v for k, v in given.items() if v is not None})
    return merged


def _run(body: Callable[[], int]) -> None:
    """Run a command body, mapping rfob errors to one stderr line and exit 2."""
    try:
        code = body()
    except RfobError as exc:
        _fail(_error_text(exc))
    raise typer.Exit(code)


def _emit(kind: str, result: Any, as_json: bool, title: str) -> None:
    if as_json:
        from rfob_cli.serialize import dumps, result_document

        sys.stdout.write(dumps(result_document(kind, result)) + "\n")
        return
    from rich.console import Console

    from rfob_cli.render import render_result

    render_result(Console(emoji=False), result, title=title)


_DESIGN_KEYS = {"env", "mass", "thrust", "gv", "d_env", "k_env", "alpha", "xi", "eta", "gamma"}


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
        Optional[float], typer.Option("--xi", help="Damping ratio xi in (0, 1]. [default: by the paper's rule]")
    ] = None,
    eta: Annotated[
        Optional[float],
        typer.Option("--eta", help="eta = p/(xi w_n) > 0, stiff environments. [default: 0.1]"),
    ] = None,
    gamma: Annotated[
        Optional[float],
        typer.Option("--gamma", help="gamma in (2D/(M g_v+2D), 1], damping environment. [default: 1]"),
    ] = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Design alpha*g, g_DOB = g_RFOB, M_mn and C_f for an environment (Sec. IV).

    Exit code 0: feasible design; 1: no feasible design at these inputs; 2: bad input.
    """
    given = dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env,
                 alpha=alpha, xi=xi, eta=eta, gamma=gamma)

    def body() -> int:
        from rfob_cli.design import design as run_design, make_inputs

        params = _merge(given, config, _DESIGN_KEYS, _DESIGN_KEYS)
        result = run_design(make_inputs(params.pop("env"), **params))
        _emit("design", result, as_json, f"Design ({result.env.value} environment)")
        if not result.feasible and not as_json:
            typer.echo(f"rfob: no feasible design: {result.reason}", err=True)
        return EXIT_OK if result.feasible else EXIT_FINDING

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
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Check a given design against (5), (16)/(23)/(35), alpha <= beta and stability.

    Exit code 0: every check passes; 1: any check fails; 2: bad input.
    """
    given = dict(env=env, mass=mass, thrust=thrust, gv=gv, d_env=d_env, k_env=k_env, alpha=alpha,
                 alpha_g=alpha_g, g_dob=g_dob, g_rfob=g_rfob, c_f=c_f, beta=beta)

    def body() -> int:
        from rfob_cli.check import check_bounds as run_check, make_check_inputs

        # No built-in alpha here: it may be implied by --alpha-g and --g-dob.
        params = _merge(given, config, _CHECK_KEYS, _CHECK_KEYS - {"alpha"})
        result = run_check(make_check_inputs(params.pop("env"), **params))
        _emit("check-bounds", result, as_json, f"Design as given ({result.env.value} environment)")
        return EXIT_OK if result.feasible else EXIT_FINDING

    _run(body)


def main() -> None:
    """Console-script entry point: usage errors become one line and exit 2."""
    try:
        code = app(standalone_mode=False)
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
        typer.echo(f"rfob: error: {prefix}{message}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    sys.exit(code if isinstance(code, int) else EXIT_OK)


def _param_name(exc: Exception) -> str | None:
    param = getattr(exc, "param", None)
    opts = getattr(param, "opts", None)
    return opts[0] if opts else None
