"""Large arrays without the kernel's synchronous compaction stalls (imported first by the package).

numpy asks for transparent huge pages on every array of 4 MB or more (madvise MADV_HUGEPAGE).
Where the kernel answers such a request by compacting memory synchronously when no huge page is
free (/sys/kernel/mm/transparent_hugepage/defrag set to `madvise` or `defer+madvise`, a common
default), a page fault can stall for milliseconds (numpy/numpy#31590). The Panda's simplifier
allocates gigabytes of temporaries: on the 2-core machine of docs/performance.md, 1 GB of fresh
array took 11 s to fill with the advice and 0.5 s without, and the full zeta sweep took 40 s with it
and 26 s without. So there, unless the user has chosen (NUMPY_MADVISE_HUGEPAGE set), zetagen turns
the advice off, for this process and the ones it starts (verify's sanitized loop, the benchmarks).
"""
from __future__ import annotations

import os

_DEFRAG = "/sys/kernel/mm/transparent_hugepage/defrag"


def compacts_synchronously(path: str = _DEFRAG) -> bool:
    """Whether a fault in a region advised for huge pages may compact memory synchronously."""
    try:
        with open(path, encoding="ascii") as f:
            setting = f.read()
    except OSError:  # not Linux, or no transparent huge pages
        return False
    chosen = setting[setting.find("[") + 1 : setting.find("]")] if "[" in setting else setting.strip()
    return chosen in ("madvise", "defer+madvise")


def avoid_compaction_stalls() -> bool:
    """Turn numpy's huge-page advice off where it stalls and the user has not chosen; True if turned off."""
    if "NUMPY_MADVISE_HUGEPAGE" in os.environ or not compacts_synchronously():
        return False
    os.environ["NUMPY_MADVISE_HUGEPAGE"] = "0"  # read by numpy when it is first imported (child processes)
    import numpy as np

    core = getattr(np, "_core", None) or np.core  # numpy 2 / numpy 1
    setter = getattr(core.multiarray, "_set_madvise_hugepage", None)
    if setter is not None:  # numpy is already imported here: set it for this process too
        setter(False)
    return True


avoid_compaction_stalls()
