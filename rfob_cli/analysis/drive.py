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
``report``, ``simulate`` and ``stability`` where they design from options, design through it;
``rfob sweep`` and ``rfob adapt``'s re-design do not judge the sampled loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

#: The floors tried in turn, above the default, where the design at the default cannot be run.
RAISED_FLOORS = (0.5, 0.6, 0.7, 0.8, 0.9)
#: How the warning of a raised floor begins (the commands that print only a loop say it on stderr).
RAISED_FLOOR_WARNING = "the damping floor is raised"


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
        parameter is left to choose and ``g_v Ts < pi`` (below it the floor cannot help), the
        design at the first floor of :data:`RAISED_FLOORS` above the default whose loop can be run,
        with a warning that says so (its inputs carry that floor); where none can, the design as it
        is, with a warning that the floors were tried.  Otherwise the design as it is (the caller's
        verdict says whether it can be run).

    Examples
    --------
    >>> from rfob_cli import design_to_run
    >>> d = design_to_run({"sample_time_s": 1e-4}, mass=0.1199, thrust=1, gv=6015.8, k_env=796.44, d_env=4.0972)
    >>> d.inputs.objective.min_damping, d.warnings[0].split(':')[0]
    (0.5, 'the damping floor is raised from 0.4 to 0.5 (--min-damping not given)')
    """
    from rfob_cli.synthesis.rules import design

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
            return replace(d, warnings=(why,) + d.warnings)
    return replace(first, warnings=first.warnings + (
        f"no damping floor of {RAISED_FLOORS[0]:g}-{RAISED_FLOORS[-1]:g} (--min-damping) gives a design the drive "
        "can run either",))
