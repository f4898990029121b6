"""Reading back the JSON that ``rfob design --json`` (or ``check-bounds
--json``) wrote, for ``rfob simulate --design FILE``.

Only what defines the loop is read: the plant and environment inputs and the
controller numbers (``alpha``, ``beta``, ``g_DOB``, ``g_RFOB``, ``C_f``).
Every field is checked (present, a finite number > 0 where it must be), so
an edited, truncated or foreign file is a :class:`~rfob_cli.errors.ConfigError`
naming the field, never a traceback.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfob_cli.synthesis.rules import Design, Env
from rfob_cli.errors import ConfigError
from rfob_cli.loop.validation import ParameterError, limited


@dataclass(frozen=True)
class LoopDesign:
    """The numbers that define a designed loop (SI units).

    Attributes
    ----------
    env : Env
        Environment model the design was made for.
    mass, thrust, gv : float
        ``M_m`` [kg], ``K_F`` [N/A], ``g_v`` [rad/s] the design assumed.
    d_env, k_env : float
        Environment the design assumed [N s/m], [N/m]; 0 where the model has
        no such term.
    alpha, beta : float
        Nominal-inertia ratio and its identified counterpart.
    g_dob, g_rfob : float
        Observer cut-offs [rad/s].
    c_f : float
        Force gain [1/kg].
    source : str
        Where it came from (a file name, or ``"design"``).
    """

    env: Env
    mass: float
    thrust: float
    gv: float
    d_env: float
    k_env: float
    alpha: float
    beta: float
    g_dob: float
    g_rfob: float
    c_f: float
    source: str = "design"

    @property
    def alpha_g(self) -> float:
        """``alpha g_DOB`` [rad/s]."""
        return self.alpha * self.g_dob


def from_design(design: Design) -> LoopDesign:
    """The loop of a feasible :class:`Design`."""
    if not design.feasible or design.g_dob is None or design.c_f is None:
        raise ConfigError("design: not feasible, there is no loop to use")
    i = design.inputs
    return LoopDesign(
        env=design.env, mass=i.mass, thrust=i.thrust, gv=i.gv, d_env=i.d_env or 0.0,
        k_env=i.k_env or 0.0, alpha=design.alpha, beta=design.beta, g_dob=design.g_dob,
        g_rfob=design.g_rfob or design.g_dob, c_f=design.c_f,
    )


def read_design_file(path: Path) -> LoopDesign:
    """Read a design JSON file written by ``rfob design --json``.

    Raises
    ------
    ConfigError
        Unreadable file, not JSON, not a design document, an infeasible
        design, or a missing or invalid field (named in the message).
    """
    where = f"--design {path}"
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{where}: not a JSON file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("kind") not in ("design", "check-bounds"):
        raise ConfigError(f"{where}: not written by `rfob design --json` (no \"kind\": \"design\")")
    if doc.get("feasible") is not True:
        raise ConfigError(f"{where}: the design is not feasible ({doc.get('reason')}); nothing to simulate")
    try:
        env = Env(doc.get("env"))
    except ValueError:
        raise ConfigError(f"{where}: field env = {doc.get('env')!r} is not damping, stiff or stiff-damping") from None
    inputs = doc.get("inputs")
    if not isinstance(inputs, dict):
        raise ConfigError(f"{where}: field inputs is missing")

    def number(container: dict[str, Any], key: str, *, allow_null: bool = False, label: str = "") -> float:
        value = container.get(key)
        name = label or key
        if value is None and allow_null:
            return 0.0
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{where}: field {name} must be a finite number > 0, got {value!r}")
        # The same tested ranges as the command-line options.
        try:
            return limited(key, value)
        except ParameterError as exc:
            raise ConfigError(f"{where}: field {name} {exc.detail}") from None

    return LoopDesign(
        env=env,
        mass=number(inputs, "mass", label="inputs.mass"),
        thrust=number(inputs, "thrust", label="inputs.thrust"),
        gv=number(inputs, "gv", label="inputs.gv"),
        d_env=number(inputs, "d_env", allow_null=env is Env.STIFF, label="inputs.d_env"),
        k_env=number(inputs, "k_env", allow_null=env is Env.DAMPING, label="inputs.k_env"),
        alpha=number(doc, "alpha"),
        beta=number(doc, "beta"),
        g_dob=number(doc, "g_dob"),
        g_rfob=number(doc, "g_rfob"),
        c_f=number(doc, "c_f"),
        source=str(path),
    )
