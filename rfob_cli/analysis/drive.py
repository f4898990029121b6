"""A design the drive can run: the objective's damping floor raised where the implemented loop needs it.

The objective's floor (``--min-damping``, default 0.4) bounds the least damping of the loop with the
velocity filter ``g_v``, the objective's model of the drive; the loop the drive runs is sampled, its
observers and pseudo-derivative discretised, with a computation delay.  Where ``g_v Ts`` is large the
fastest design at the floor can be unstable sampled: of 300 environments drawn log-uniform (M
0.02-20 kg, g_v 200-1e4 rad/s, D 0.1-1e4 N s/m, K 1-1e6 N/m), 16 fast designs at the default floor
were unstable at ``Ts = 0.1 ms``, all at ``g_v Ts`` = 0.49-0.86, and every one was stable at a floor
of 0.6 (14 at 0.5).  :func:`design_to_run` therefore raises a floor the user did not give, in steps of
0.1 (:data:`RAISED_FLOORS`), to the first whose design the drive can run, and says so in the
design's warnings.  A floor the user gave is kept (the verdict then suggests a higher one), and the
paper's rules have no floor to raise.  ``rfob design`` (not with ``--ideal``), and ``export``,
``report``, ``simulate`` and ``stability`` where they design from options, design through it.
``rfob sweep`` keeps its designs (the design of ``rfob design`` with the floor given, a point at a
time) and judges them on the drive with :func:`sweep_on_drive`: the sampled loop at up to
:data:`~rfob_cli.synthesis.sweep.JUDGED_POINTS` of its points; ``rfob adapt``'s re-design does not
judge the sampled loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

from rfob_cli.records import frozen

#: The floors tried in turn, above the default, where the design at the default cannot be run.
RAISED_FLOORS = (0.5, 0.6, 0.7, 0.8, 0.9)
#: How the warning of a raised floor begins (the commands that print only a loop say it on stderr).
RAISED_FLOOR_WARNING = "the damping floor is raised"
#: The :class:`~rfob_cli.loop.model.Loop` fields that say how the drive runs a loop.
DRIVE_FIELDS = ("sample_time_s", "delay_samples", "velocity_discretization", "dob_discretization",
                "rfob_discretization")


def drive_settings(implementation: Mapping[str, Any] | None = None) -> dict:
    """The drive's :class:`~rfob_cli.loop.model.Loop` fields, checked as the sampled loop's model needs
    them, so that a caller can refuse them before the work that leads to the judgement: the sample
    time in ``[1e-7, 1]`` s (:data:`rfob_cli.analysis.sampled.MIN_SAMPLE_TIME_S`), the delay an
    integer of 0-8 samples, each discretisation a method of
    :data:`rfob_cli.loop.discretization.METHODS`.

    Raises
    ------
    rfob_cli.errors.ParameterError
        A value outside its range, or a field that is not one of these.

    Examples
    --------
    >>> from rfob_cli import drive_settings
    >>> drive_settings({"sample_time_s": 2e-4, "delay_samples": 1})
    {'sample_time_s': 0.0002, 'delay_samples': 1}
    """
    from rfob_cli.analysis.sampled import MAX_SAMPLE_TIME_S, MIN_SAMPLE_TIME_S
    from rfob_cli.loop.validation import delay_samples, discretization, invalid, number

    changes = dict(implementation or {})
    for name, value in changes.items():
        if name == "sample_time_s":
            changes[name] = number(name, value, lo=MIN_SAMPLE_TIME_S, hi=MAX_SAMPLE_TIME_S)
        elif name == "delay_samples":
            changes[name] = delay_samples(name, value)
        elif name in DRIVE_FIELDS:  # the three discretisations
            changes[name] = discretization(name, value)
        else:
            invalid(name, value, "sample_time_s, delay_samples or a *_discretization field of the drive")
    return changes


def runnable(loop) -> bool:
    """Whether the drive can run the sampled loop of ``loop`` (at its sample time, discretisations and
    delay): stable, as :func:`rfob_cli.analysis.performance.implementation_findings` judges it.  (The
    loop with ``g_v``, the other half of that verdict, is the design's own
    ``stable_with_velocity_filter``: it does not depend on the sampling.)"""
    from rfob_cli.analysis.sampled import sampled_loop
    from rfob_cli.errors import ParameterError

    try:
        return bool(sampled_loop(loop, margins=False).stable)
    except ParameterError:
        return True  # not judged here: the command's own check of the sample time says what is wrong


def design_to_run(implementation: Mapping[str, Any] | None = None, *, raise_floor: bool = True, **options: Any):
    """:func:`rfob_cli.design` with the loop as the drive runs it, its damping floor raised where needed.

    Parameters
    ----------
    implementation : mapping, optional
        :class:`~rfob_cli.loop.model.Loop` fields of the drive (``sample_time_s``, ``delay_samples``,
        the discretisations), validated by the caller; the Loop's defaults where absent.
    raise_floor : bool, optional
        False: the design with ``implementation`` applied, never re-designed (``rfob design
        --ideal``, whose verdict does not judge the implemented loop).
    **options
        :func:`rfob_cli.design`'s keywords.

    Returns
    -------
    Design
        ``design(**options)`` with ``implementation`` applied to its loop; where that loop cannot be
        run (:func:`runnable`), the objective is not ``paper``, ``min_damping`` is not given, a
        parameter is left to choose and ``g_v Ts < pi`` (at or above it the floor cannot help), the
        design at the first floor of :data:`RAISED_FLOORS` above the default whose loop can be run,
        with a warning that says so, its inputs carry that floor and its ``choices`` end with
        ``Choice("min_damping", floor, "raised from the default ...")``; where none can, the design as it
        is, with a warning that the floors were tried.  Otherwise the design as it is (the caller's
        verdict says whether it can be run).

    Examples
    --------
    >>> from rfob_cli import design_to_run
    >>> d = design_to_run({"sample_time_s": 1e-4}, mass=0.1199, thrust=1, gv=6015.8, k_env=796.44, d_env=4.0972)
    >>> d.inputs.objective.min_damping, d.warnings[0].split(':')[0]
    (0.5, 'the damping floor is raised from 0.4 to 0.5 (--min-damping not given)')
    >>> d.choices[-1].parameter, d.choices[-1].value
    ('min_damping', 0.5)
    """
    from rfob_cli.synthesis.rules import Choice, design

    changes = dict(implementation or {})
    first = design(**options)
    if first.loop is None:
        return first
    first = replace(first, loop=replace(first.loop, **changes))
    obj = first.inputs.objective
    if not raise_floor or not first.feasible or obj.name == "paper" or options.get("min_damping") is not None \
            or (first.stable_with_velocity_filter and runnable(first.loop)):
        return first
    loop = first.loop
    if loop.g_v_rad_s * loop.sample_time_s >= math.pi or all(c.rule == "given" for c in first.choices):
        # no floor helps: the velocity filter at or above the Nyquist frequency (a shorter Ts is the
        # remedy, as the verdict says), or every free parameter given (the floor chooses nothing)
        return first
    for floor in RAISED_FLOORS:
        if floor <= obj.min_damping:
            continue
        d = design(**{**options, "min_damping": floor})
        if d.loop is None or not d.feasible:
            continue
        d = replace(d, loop=replace(d.loop, **changes))
        if d.stable_with_velocity_filter and runnable(d.loop):
            loop = d.loop
            why = (f"{RAISED_FLOOR_WARNING} from {obj.min_damping:g} to {floor:g} (--min-damping not given): "
                   f"at {obj.min_damping:g} the loop the drive runs (Ts = {loop.sample_time_s:g} s, delay "
                   f"{loop.delay_samples}) is unstable; give --min-damping to keep a floor")
            # the structured record of the raise (the choices of the JSON), beside the warning
            raised = Choice("min_damping", floor, f"raised from the default {obj.min_damping:g}: the loop the "
                            f"drive runs is unstable at {obj.min_damping:g} (--min-damping not given)")
            return replace(d, warnings=(why,) + d.warnings, choices=d.choices + (raised,))
    return replace(first, warnings=first.warnings + (
        f"no damping floor of {RAISED_FLOORS[0]:g}-{RAISED_FLOORS[-1]:g} (--min-damping) gives a design the drive "
        "can run either",))


@frozen
class SweepDriveCheck:
    """:func:`sweep_on_drive` result: a sweep's designs judged on the loop the drive runs.

    Attributes
    ----------
    sample_time_s : float
        Sample time of the drive [s].
    delay_samples : int
        Computation delay [samples].
    velocity_discretization, dob_discretization, rfob_discretization : str
        How the pseudo-derivative and the two observers are discretised.
    variable : str
        The swept input, ``"k_env"`` or ``"d_env"``.
    points : int
        Points of the sweep.
    judged_index : tuple of int
        The summary's rows to judge: :data:`~rfob_cli.synthesis.sweep.JUDGED_POINTS` evenly spaced
        in index (every point of a sweep with at most that many; the points between are not judged).
    checked_index : tuple of int
        Those with a design (feasible): the loops judged.
    unstable_index : tuple of int
        Those whose sampled loop is unstable (as :func:`runnable` judges it).
    unstable_values : tuple of float
        The swept variable there [N/m or N s/m].
    spectral_radius : tuple of float
        The largest pole modulus of each loop of ``checked_index`` (below 1: stable; how near 1
        says how near the drive is to not running it).
    """

    sample_time_s: float
    delay_samples: int
    velocity_discretization: str
    dob_discretization: str
    rfob_discretization: str
    variable: str
    points: int
    judged_index: tuple[int, ...]
    checked_index: tuple[int, ...]
    unstable_index: tuple[int, ...]
    unstable_values: tuple[float, ...]
    spectral_radius: tuple[float, ...]

    @property
    def runnable(self) -> bool:
        """Whether the drive can run every design judged."""
        return not self.unstable_index

    @property
    def every_point_judged(self) -> bool:
        """Whether the judged rows are every point of the sweep (those without a design have no loop
        to judge); else the points between them are not judged."""
        return len(self.judged_index) == self.points


def sweep_on_drive(summary, implementation: Mapping[str, Any] | None = None) -> SweepDriveCheck:
    """A sweep's designs judged on the loop the drive runs (as :func:`runnable`, but a sample time
    outside the model's range is refused, :func:`drive_settings`, not passed over).

    Parameters
    ----------
    summary : SweepSummary
        :func:`rfob_cli.sweep_summary` of a sweep, or :func:`rfob_cli.stream_sweep`'s (the same):
        its ``judged`` points.
    implementation : mapping, optional
        :class:`~rfob_cli.loop.model.Loop` fields of the drive (``sample_time_s``, ``delay_samples``,
        the discretisations), validated by the caller; the Loop's defaults where absent.

    Returns
    -------
    SweepDriveCheck
        Each judged point's loop is the one ``rfob design`` builds from the sweep's ``g_DOB`` and
        ``C_f`` there (``beta = alpha``, ``g_RFOB = g_DOB``), with ``implementation`` applied.

    Examples
    --------
    >>> from rfob_cli import env_range, sweep, sweep_on_drive, sweep_summary
    >>> r = sweep("stiff-damping", env_range(10, 1e4, 12), mass=0.1199, thrust=1, gv=6015.8, d_env=4.0972)
    >>> c = sweep_on_drive(sweep_summary(r), {"sample_time_s": 1e-4})
    >>> len(c.checked_index), c.runnable
    (12, False)
    """
    from rfob_cli.analysis.sampled import sampled_loop
    from rfob_cli.loop.model import Loop

    changes = drive_settings(implementation)
    inp, judged = summary.inputs, summary.judged
    checked, unstable, values, radius = [], [], [], []
    for q in range(judged["rows"].size):
        if not judged["feasible"][q]:
            continue
        i = int(judged["rows"][q])
        k, d = float(judged["k_env"][q]), float(judged["d_env"][q])
        loop = Loop.from_gains(mass_kg=inp.mass, thrust_n_per_a=inp.thrust, g_v_rad_s=inp.gv,
                               d_env_n_s_per_m=0.0 if math.isnan(d) else d,
                               k_env_n_per_m=0.0 if math.isnan(k) else k, g_dob_rad_s=float(judged["g_dob"][q]),
                               c_f_per_kg=float(judged["c_f"][q]), alpha=inp.alpha, env=summary.env, **changes)
        model = sampled_loop(loop, margins=False)  # (drive_settings has checked the sample time)
        checked.append(i)
        radius.append(float(model.spectral_radius))
        if not model.stable:
            unstable.append(i)
            values.append(k if summary.variable == "k_env" else d)
    # the drive's settings: the Loop's defaults with the changes (the same for every point)
    defaults = {f.name: f.default for f in fields(Loop) if f.name in DRIVE_FIELDS}
    return SweepDriveCheck(**{**defaults, **changes}, variable=summary.variable, points=int(summary.points),
                           judged_index=tuple(int(i) for i in judged["rows"]), checked_index=tuple(checked),
                           unstable_index=tuple(unstable), unstable_values=tuple(values),
                           spectral_radius=tuple(radius))
