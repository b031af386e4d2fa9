"""RMS: the application-aware configuration search of the RMS paper (§5, Eqs. 3–5).

Three steps, each a set of cached trials: (1) the fastest base model whose REL ≤ γ, (2) the augmentation
recipe × loss with the lowest REL, (3) the smallest compression with REL ≤ γ and latency ≤ τ.

Modules: ``config`` (the validated search config, presets, overrides), ``presets/`` (application presets as
YAML), ``trials`` (hashing, the cache), ``jobs`` (what each kind of trial computes), ``executors`` (in-process,
process pool, Ray), ``steps`` (the three selections as pure functions), ``search`` (the driver), ``report``
(Markdown/HTML tables and plots). The command line: ``rtdepth rms CONFIG|--preset NAME --out DIR``.
"""

from .config import (
    ConfigError,
    SearchConfig,
    list_presets,
    load_search_config,
    preset_dict,
    validate_search_config,
)
from .executors import LocalExecutor, ProcessExecutor, RayExecutor, make_executor
from .search import RMSSearch, SearchError, run_search
from .steps import Option, Selection, pareto_front, select_base, select_compression, select_recipe
from .trials import TrialStore, canonical_json, trial_hash

__all__ = [
    "ConfigError",
    "LocalExecutor",
    "Option",
    "ProcessExecutor",
    "RMSSearch",
    "RayExecutor",
    "SearchConfig",
    "SearchError",
    "Selection",
    "TrialStore",
    "canonical_json",
    "list_presets",
    "load_search_config",
    "make_executor",
    "pareto_front",
    "preset_dict",
    "run_search",
    "select_base",
    "select_compression",
    "select_recipe",
    "trial_hash",
    "validate_search_config",
]
