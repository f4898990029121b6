"""The force loop: one object from design to simulation.

A :class:`Loop` holds what the drive runs (Figs. 1, 3 and 4 of the paper):
the plant the controller is designed for, the DOB's nominal and the RFOB's
identified parameters, the observer cut-offs, the velocity filter, the force
gain and the sample time, plus the controller's friction model, current
limit and approach position gains.  ``rfob design`` produces one,
``check-bounds`` and ``stability`` analyse one, ``simulate`` runs one,
``identify`` and ``adapt`` produce and update one.

Conventions (docs/paper-notes.md, "Conventions"): ``K_Fn = K_F_hat = K_F``,
so ``alpha = M_mn K_F/(M_m K_Fn)`` gives ``M_mn = alpha M_m`` (eq. (1)) and
``beta = M_mn K_F_hat/(M_hat K_Fn)`` gives ``M_hat = M_mn / beta``.
"""

from __future__ import annotations

import math
from dataclasses import fields
from enum import Enum
from typing import Any

from rfob_cli.records import frozen

__all__ = ["Env", "Loop", "Plant", "Environment", "TableI", "TABLE_I"]


class Env(str, Enum):
    """Environment model of Sec. IV."""

    DAMPING = "damping"
    STIFF = "stiff"
    STIFF_DAMPING = "stiff-damping"


@frozen
class TableI:
    """The built-in defaults: the paper's Table I plant and the Fig. 7 environment.

    Attributes
    ----------
    env : str
        Environment model, ``"stiff-damping"``.
    mass_kg, thrust_n_per_a : float
        ``M_m`` = 0.025 kg, ``K_F`` = 0.5 N/A.
    g_v_rad_s : float
        Velocity-filter cut-off ``g_v`` = 1000 rad/s.
    d_env_n_s_per_m, k_env_n_per_m : float
        ``D_env`` = 2 N s/m, ``K_env`` = 6500 N/m.
    alpha : float
        ``alpha`` = 1 (Fig. 8).
    sample_time_s : float
        Controller sample time, 1e-4 s.
    """

    env: str = "stiff-damping"
    mass_kg: float = 0.025
    thrust_n_per_a: float = 0.5
    g_v_rad_s: float = 1000.0
    d_env_n_s_per_m: float = 2.0
    k_env_n_per_m: float = 6500.0
    alpha: float = 1.0
    sample_time_s: float = 1e-4


TABLE_I = TableI()
"""The one source of the built-in defaults (every command and function uses it)."""


@frozen
class Plant:
    """True linear-motor plant (eq. (40), friction eq. (41)).

    Attributes
    ----------
    mass_kg : float
        ``M_m`` (> 0).
    thrust_coefficient_n_per_a : float
        ``K_F`` (> 0).
    viscous_friction_n_s_per_m : float
        ``k_vsc`` (>= 0).
    coulomb_friction_n : float
        ``k_clmb`` (>= 0).
    coulomb_smoothing_m_per_s : float
        ``v_s`` of ``k_clmb tanh(v/v_s)`` (> 0).
    external_force_n : float
        ``F_ext``: constant external force along ``+x`` (finite; gravity
        ``+M g`` for a vertical axis whose ``+x`` points down, towards the
        environment).
    """

    mass_kg: float
    thrust_coefficient_n_per_a: float
    viscous_friction_n_s_per_m: float = 0.0
    coulomb_friction_n: float = 0.0
    coulomb_smoothing_m_per_s: float = 1e-3
    external_force_n: float = 0.0


@frozen
class Environment:
    """Spring-damper environment of eq. (6).

    Attributes
    ----------
    stiffness_n_per_m : float
        ``K_env`` (>= 0).
    damping_n_s_per_m : float
        ``D_env`` (>= 0).
    position_m : float
        ``x_env``, the wall position at rest.
    contact : {"unilateral", "bilateral"}
        Unilateral: force only for ``x >= x_env`` and clamped to ``>= 0``.
        Bilateral: linear spring-damper everywhere.
    """

    stiffness_n_per_m: float
    damping_n_s_per_m: float = 0.0
    position_m: float = 0.0
    contact: str = "unilateral"


@frozen
class Loop:
    """The DOB/RFOB force loop as the drive runs it (SI units).

    Attributes
    ----------
    env : Env
        Environment model the loop is designed for.
    mass_kg, thrust_n_per_a : float
        Plant the controller is designed for: ``M_m`` [kg], ``K_F`` [N/A].
    g_v_rad_s : float
        Cut-off of the pseudo-derivative velocity ``g_v s/(s + g_v) x`` [rad/s].
    d_env_n_s_per_m, k_env_n_per_m : float
        Environment the loop is designed for; 0 where the model has no
        such term (stiff: no damping; damping: no stiffness).
    alpha, beta : float
        ``alpha = M_mn K_F/(M_m K_Fn)`` (eq. (1)) and ``beta = M_mn
        K_F_hat/(M_hat K_Fn)`` (Sec. III).
    g_dob_rad_s, g_rfob_rad_s : float
        Observer cut-offs ``g_DOB``, ``g_RFOB`` [rad/s].
    c_f_per_kg : float
        Force gain of ``a_des = C_f (F_ref - F_load_hat)`` [1/kg].
    sample_time_s : float
        Controller sample time ``Ts`` [s].
    viscous_friction_hat_n_s_per_m, coulomb_friction_hat_n : float
        The RFOB's friction model ``F_frc_hat`` (eq. (41)); 0: none.
    coulomb_smoothing_hat_m_per_s : float
        ``v_s`` of its ``tanh(v/v_s)`` Coulomb term [m/s].
    disturbance_hat_n : float
        Constant disturbance ``F_d_hat`` subtracted in the RFOB (eq. (42)).
    current_limit_a : float
        Current saturation ``I_max`` [A] (``inf``: none).
    position_kp_per_s2, position_kv_per_s : float
        Approach position controller ``a_des = K_P (x_t - x) - K_V v``
        (Table II: 1200, 90).
    velocity_discretization, dob_discretization, rfob_discretization : str
        How the velocity filter and the DOB and RFOB Q-filters are
        discretised: ``"zoh"`` (default, the kernel's since version 1),
        ``"tustin"``, ``"backward-euler"`` or ``"forward-euler"``
        (:mod:`rfob_cli.loop.discretization`).
    delay_samples : int
        Computation delay: the current computed at sample ``k`` is applied
        at ``k + delay_samples`` (0 to 8; default 0, the paper's and the
        kernel's loop; 1 for a drive that applies the command at the next
        interrupt).

    Examples
    --------
    >>> from rfob_cli import Loop
    >>> loop = Loop.from_gains(mass_kg=0.025, thrust_n_per_a=0.5, g_v_rad_s=1000.0,
    ...                        d_env_n_s_per_m=2.0, k_env_n_per_m=6500.0,
    ...                        g_dob_rad_s=342.9, c_f_per_kg=2.2901)
    >>> loop.alpha_g_rad_s, loop.nominal_mass_kg, loop.identified_mass_kg
    (342.9, 0.025, 0.025)
    """

    env: Env
    mass_kg: float
    thrust_n_per_a: float
    g_v_rad_s: float
    d_env_n_s_per_m: float
    k_env_n_per_m: float
    alpha: float
    beta: float
    g_dob_rad_s: float
    g_rfob_rad_s: float
    c_f_per_kg: float
    sample_time_s: float = TABLE_I.sample_time_s
    viscous_friction_hat_n_s_per_m: float = 0.0
    coulomb_friction_hat_n: float = 0.0
    coulomb_smoothing_hat_m_per_s: float = 1e-3
    disturbance_hat_n: float = 0.0
    current_limit_a: float = math.inf
    position_kp_per_s2: float = 1200.0
    position_kv_per_s: float = 90.0
    velocity_discretization: str = "zoh"
    dob_discretization: str = "zoh"
    rfob_discretization: str = "zoh"
    delay_samples: int = 0

    # ------------------------------------------------------------ derived (once)

    @property
    def alpha_g_rad_s(self) -> float:
        """``alpha g_DOB`` [rad/s], the product Sec. IV designs."""
        return self.alpha * self.g_dob_rad_s

    @property
    def nominal_thrust_n_per_a(self) -> float:
        """``K_Fn`` [N/A] (= ``K_F``)."""
        return self.thrust_n_per_a

    @property
    def identified_thrust_n_per_a(self) -> float:
        """``K_F_hat`` [N/A] (= ``K_F``)."""
        return self.thrust_n_per_a

    @property
    def nominal_mass_kg(self) -> float:
        """``M_mn = alpha M_m K_Fn / K_F = alpha M_m`` [kg] (eq. (1), ``K_Fn = K_F``)."""
        return self.alpha * self.mass_kg

    @property
    def identified_mass_kg(self) -> float:
        """``M_hat = M_mn K_F_hat / (beta K_Fn) = M_mn / beta`` [kg] (Sec. III, ``K_F_hat = K_Fn``)."""
        return self.nominal_mass_kg / self.beta

    # ------------------------------------------------------------ construction

    @classmethod
    def from_gains(cls, *, mass_kg: float, thrust_n_per_a: float, g_v_rad_s: float,
                   d_env_n_s_per_m: float, k_env_n_per_m: float, g_dob_rad_s: float,
                   c_f_per_kg: float, alpha: float = 1.0, beta: float | None = None,
                   g_rfob_rad_s: float | None = None, env: Env | str | None = None,
                   **options: Any) -> "Loop":
        """A loop from the paper's design quantities.

        ``beta`` defaults to ``alpha`` (perfect identification), ``g_RFOB``
        to ``g_DOB``; ``env`` to the model that has the environment's
        non-zero terms.  No validation: :func:`rfob_cli.check` and the
        other entry points validate what they are given.
        """
        if env is None:
            env = (Env.DAMPING if k_env_n_per_m == 0.0 else
                   Env.STIFF if d_env_n_s_per_m == 0.0 else Env.STIFF_DAMPING)
        return cls(env=Env(env), mass_kg=mass_kg, thrust_n_per_a=thrust_n_per_a,
                   g_v_rad_s=g_v_rad_s, d_env_n_s_per_m=d_env_n_s_per_m,
                   k_env_n_per_m=k_env_n_per_m, alpha=alpha,
                   beta=alpha if beta is None else beta, g_dob_rad_s=g_dob_rad_s,
                   g_rfob_rad_s=g_dob_rad_s if g_rfob_rad_s is None else g_rfob_rad_s,
                   c_f_per_kg=c_f_per_kg, **options)

    # ------------------------------------------------------------ models

    def plant(self) -> Plant:
        """The plant the loop is designed for (no friction, no external force)."""
        return Plant(self.mass_kg, self.thrust_n_per_a)

    def environment(self) -> Environment:
        """The environment the loop is designed for, at ``x_env = 0``, unilateral contact."""
        return Environment(self.k_env_n_per_m, self.d_env_n_s_per_m)

    def state_space(self, *, ideal_velocity: bool = False):
        """The closed force loop assembled block by block (plant, DOB, RFOB, controller).

        Returns
        -------
        rfob_cli.loop.blockdiagram.StateSpace
            ``x' = A x + B F_ref``, ``F_load_hat = C x + D F_ref``, with the
            pseudo-derivative ``g_v`` in the loop unless ``ideal_velocity``.

        Examples
        --------
        >>> import numpy as np
        >>> from rfob_cli import Loop
        >>> loop = Loop.from_gains(mass_kg=0.025, thrust_n_per_a=0.5, g_v_rad_s=1000.0,
        ...                        d_env_n_s_per_m=2.0, k_env_n_per_m=6500.0,
        ...                        g_dob_rad_s=342.9, c_f_per_kg=2.2901)
        >>> ss = loop.state_space(ideal_velocity=True)
        >>> ss.states
        ('x', 'v', 'q_dob', 'q_rfob')
        >>> np.round(np.sort_complex(ss.poles())[:2], 2)
        array([-342.9  +0.j  , -201.38-461.42j])
        """
        from rfob_cli.loop.blockdiagram import force_loop

        return force_loop(self, ideal_velocity=ideal_velocity)

    def to_control(self, *, ideal_velocity: bool = False):
        """The block-diagram model as a ``control.StateSpace`` (python-control).

        Raises
        ------
        rfob_cli.errors.MissingExtraError
            python-control is not installed.
        """
        try:
            import control
        except ImportError:
            from rfob_cli.errors import MissingExtraError

            raise MissingExtraError("Loop.to_control needs python-control: pip install control") from None
        ss = self.state_space(ideal_velocity=ideal_velocity)
        return control.ss(ss.A, ss.B, ss.C, ss.D)

    # ------------------------------------------------------------ serialisation

    def as_dict(self) -> dict[str, Any]:
        """The ``loop`` block of every JSON document: each field, then the derived values."""
        data: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            data[f.name] = value.value if isinstance(value, Env) else value
        data["alpha_g_rad_s"] = self.alpha_g_rad_s
        data["nominal_mass_kg"] = self.nominal_mass_kg
        data["nominal_thrust_n_per_a"] = self.nominal_thrust_n_per_a
        data["identified_mass_kg"] = self.identified_mass_kg
        data["identified_thrust_n_per_a"] = self.identified_thrust_n_per_a
        return data
