"""The machine's memory, and the one check every size estimate goes through before anything is allocated."""

from __future__ import annotations

import math
import os

from .config import ConfigError

#: a run may use at most this share of the machine's memory for one allocation it can estimate
MEMORY_SHARE = 0.5


def machine_memory() -> float:
    """Physical memory of this machine [bytes] (inf where the OS does not tell)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def check_memory(need: float, what: str, kind: str, advice: str) -> None:
    """Refuse `what` (about `need` bytes of `kind`) with one line when it exceeds the share of memory a run
    may use."""
    have = machine_memory()
    if need > MEMORY_SHARE * have:
        raise ConfigError(f"{what}: about {need / 2**30:.3g} GiB of {kind}; this machine has "
                          f"{have / 2**30:.3g} GiB. {advice}")  # fmt: skip
