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
* :mod:`.ssp`, :mod:`.system`: an SSP system of FMUs read and checked (:func:`open_ssp`), and
  :class:`SystemPlant`, one :class:`FmuPlant` per component under a fixed-step master.
  :func:`open_archive` opens either kind of file ``--fmu`` names.

FMU log messages go to the ``esn_fmu.fmu`` logger.
"""

from __future__ import annotations

from ..errors import FmuConfigError
from .archive import ARCHIVE_LIMITS, FmuArchive, describe_fmu, open_fmu, platform_folder
from ..config import FmuPlantConfig
from .plant import FmuPlant
from .ssp import SspArchive, is_ssp, open_ssp
from .system import SystemPlant


def open_archive(path, parsed=None) -> "FmuArchive | SspArchive":
    """The file ``--fmu`` names opened: an SSP system (``.ssp``, :func:`open_ssp`) or an FMU
    (:func:`open_fmu`, reusing the coordinator's ``parsed`` description)."""
    return open_ssp(path) if is_ssp(path) else open_fmu(path, parsed)


__all__ = [
    "ARCHIVE_LIMITS",
    "FmuArchive",
    "FmuConfigError",
    "FmuPlant",
    "FmuPlantConfig",
    "SspArchive",
    "SystemPlant",
    "describe_fmu",
    "is_ssp",
    "open_archive",
    "open_fmu",
    "open_ssp",
    "platform_folder",
]
