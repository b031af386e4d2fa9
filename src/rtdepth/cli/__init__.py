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
    """Run the command; an environment error that escaped every command's own checks (a disk that filled up,
    memory that ran out) still ends in one line and exit 2, never a traceback."""
    import errno

    from .console import EXIT_USAGE, err
    from rich.markup import escape

    try:
        app()
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        why = (e.strerror or str(e)).lower() if e.errno != errno.ENOSPC else "no space left on device"
        err.print(f"[red]error:[/] {escape(where + why)}", soft_wrap=True, highlight=False)
        raise SystemExit(EXIT_USAGE) from None
    except MemoryError:
        err.print("[red]error:[/] out of memory (the input is too large for this machine)", highlight=False)
        raise SystemExit(EXIT_USAGE) from None


__all__ = ["app", "main"]
