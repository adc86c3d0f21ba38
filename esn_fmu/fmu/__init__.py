"""FMU plants: any FMI 1.0 / 2.0 / 3.0 FMU (co-simulation or model exchange) behind the plant
protocol.

Layers, one module each, as FMPy has them:

* :mod:`.archive`: the archive checked (refusing unsafe files), extracted once, its
  model description read once; :func:`describe_fmu` for ``esn-fmu inspect``.
* :mod:`.fmi1`, :mod:`.fmi2`, :mod:`.fmi3`: one thin binding per standard (its
  function table and the calls, component first), over :mod:`._binding`; :mod:`.bindings`
  picks and loads one.
* :mod:`.variables`: names to value references, user values typed from the model description.
* :mod:`.resolution`: the config resolved against the FMU, in one place: the default experiment,
  the declared ranges, every scale and offset by its mode (an open-loop experiment where the mode
  needs one), what ``inspect`` prints.
* :mod:`.ports`, :mod:`.records`: the inputs and outputs set or got with one call; the recorded
  variables.
* :mod:`.co_simulation`, :mod:`.model_exchange` (over :mod:`.cvode` and :mod:`.events`),
  :mod:`.compiled`: stepping, from Python and from compiled code; :mod:`.saved`: FMU states.
* :mod:`.plant`: :class:`FmuPlant`, version-neutral, composing them: the instances' lifecycle and
  stepping, failures.

FMU log messages go to the ``esn_fmu.fmu`` logger.
"""

from __future__ import annotations

from ..errors import FmuConfigError
from .archive import ARCHIVE_LIMITS, FmuArchive, describe_fmu, open_fmu, platform_folder
from ..config import FmuPlantConfig
from .plant import FmuPlant

__all__ = [
    "ARCHIVE_LIMITS",
    "FmuArchive",
    "FmuConfigError",
    "FmuPlant",
    "FmuPlantConfig",
    "describe_fmu",
    "open_fmu",
    "platform_folder",
]
