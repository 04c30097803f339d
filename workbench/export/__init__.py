"""Controllers that leave Python: standalone C libraries and software-in-the-loop runs.

:mod:`workbench.export.lqr_c` writes the C source of a sampled LQR law (pure: file texts);
:mod:`workbench.export.library` builds it and calls it through ``ctypes`` as a controller of the
closed loop; :mod:`workbench.export.sil` runs a study's scenarios with the Python controller and
with the built library and compares them.
"""

from workbench.export.lqr_c import CLibrary, lqr_c_library

__all__ = ["CLibrary", "lqr_c_library"]
