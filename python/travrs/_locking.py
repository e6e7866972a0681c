"""An instance lock for the classes whose state several threads may change
(``PrototypeSegmenter``, ``TrajectoryMemory``, ``OnlineAdapter``), which
pickling and copying leave out: a copy gets a fresh, unheld lock, as the
classes pickled and copied before they had one."""

from __future__ import annotations

import threading
from typing import Any, Dict


class Locked:
    """Mixin: ``self._lock``, a ``threading.Lock`` made by ``_init_lock``
    (call it in ``__init__``), not pickled or copied."""

    _lock: threading.Lock

    def _init_lock(self) -> None:
        self._lock = threading.Lock()

    def __getstate__(self) -> Dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_lock", None)
        return state

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._init_lock()
