"""rtdepth: real-time monocular metric depth estimation.

Layers (each imports only from the ones above it): ``data``/``losses``/``metrics`` (core) → ``models`` →
``engine`` → ``deploy`` → ``rms`` → ``cli``. See docs/ARCHITECTURE.md.
"""

__version__ = "0.1.0"
