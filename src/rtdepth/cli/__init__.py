"""The ``rtdepth`` command. Each command lives in its own module under ``rtdepth.cli``."""

from .app import app

# Command modules register themselves on import (one line per file).
# -- command modules --
from . import synth  # noqa: F401
from . import evaluate, predict, train  # noqa: F401
from . import models  # noqa: F401
from . import bench, export  # noqa: F401
from . import compress  # noqa: F401
from . import rms  # noqa: F401
from . import demo  # noqa: F401
from . import serve  # noqa: F401
from . import assess, degrade, restore  # noqa: F401
from . import route  # noqa: F401
from . import slam  # noqa: F401
from . import perceive  # noqa: F401
from . import adapt  # noqa: F401
# -- end command modules --


def main() -> None:
    app()


__all__ = ["app", "main"]
