"""rfob: design calculator for DOB/RFOB-based robust force control.

Implements the analysis and design method of E. Sariyildiz and K. Ohnishi,
"An Adaptive Reaction Force Observer Design", IEEE/ASME Trans. Mechatronics,
2014.  Computation lives in pure modules (``design``, ``loop``,
``blockdiagram``, ``check``); only ``cli`` knows about typer and rich.
"""

__version__ = "0.1.0"
