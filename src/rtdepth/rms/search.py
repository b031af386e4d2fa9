"""The RMS search driver: the three steps of §5.2 run as cached trials, then the report and the final artifact.

::

    result = run_search(load_search_config(preset="quick"), "runs/rms_quick")
    result["choice"]  # {"B*": "speed_050", "D*": "ori+flip", "L*": "SigL", "Q*": "fp16", "feasible": True, ...}

1. **Base model** (Eq. 3): every candidate is trained on the original data with SigLoss (or, with
   ``train: false``, evaluated as it is); its REL on the validation split and its latency on the target
   backend are measured; :func:`rtdepth.rms.steps.select_base` picks B*.
2. **Recipe and loss** (Eq. 4): B* is trained with every recipe × loss (``step2_init: scratch`` — each
   cell trained from the initialisation as in the paper's Table 3, whose Ori./SigL cell is step 1's
   figure — or ``step1``: further training from step 1's weights); :func:`~rtdepth.rms.steps.select_recipe`
   picks D*, L* and so W*. A B* with ``train: false`` skips this step (W* = its weights), and says so.
3. **Compression** (Eq. 5): W* is compressed with every scheme; REL, size and latency are measured;
   :func:`~rtdepth.rms.steps.select_compression` picks Q*, whose artifact is copied to ``OUT/final/``.

Every trial is cached in ``OUT/trials/<hash>/`` (:mod:`rtdepth.rms.trials`): rerunning a search — after it
finished, or after it was killed at any moment — skips the finished trials and resumes an interrupted training
trial from its checkpoint, so it ends with the same choice without repeating finished work. Training and
compression trials run on the executor (in-process, a process pool, Ray); latency is measured afterwards in
this process, one model at a time, so that parallel training cannot distort it.

Outputs: ``OUT/search.yaml`` (the resolved config), ``OUT/result.json`` (B*, D*, L*, Q*, every trial's figures
and which constraints held), ``OUT/report.md`` and ``OUT/report.html`` (:mod:`rtdepth.rms.report`),
``OUT/final/`` (the deployable artifact, loadable with :func:`rtdepth.deploy.load_runtime`).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from concurrent.futures import Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .. import __version__
from ..utils import write_bytes_atomic, write_json_atomic
from .config import CandidateConfig, LossSpec, SearchConfig, config_to_dict
from .executors import Executor, make_executor
from .jobs import artifact_format, machine_fingerprint, run_job
from .steps import Option, Selection, select_base, select_compression, select_recipe
from .trials import TRIAL_FORMAT, TrialStore, file_digest, folder_digest, trial_hash

__all__ = ["RMSSearch", "SearchError", "run_search", "data_identity", "RESULT_FORMAT"]

RESULT_FORMAT = 1
LOCK_NAME = ".lock"


class SearchError(RuntimeError):
    """The search cannot go on (no usable data, no option at a step, a worker died); the message says why."""


@dataclass
class Planned:
    """A trial the driver wants: its label for humans, hash, spec, and the unhashed inputs it needs."""

    label: str
    hash: str
    spec: dict[str, Any]
    inputs: dict[str, Any]


# --- the data identity ---------------------------------------------------------------------------------------
def data_identity(cfg: SearchConfig, root: Path) -> dict[str, Any]:
    """What the trials' data *is*, for their hashes: the reader, splits, training size and options, and

    * for a synthetic dataset: the rendering block of ``dataset.json`` and a digest of every rendered file —
      not where it lies, so the same rendering elsewhere reuses the trials, and a changed renderer does not;
    * otherwise: the dataset's absolute root and digests of its ``dataset.json`` and split files (images are
      not read: a dataset edited in place under the same root and split lists is not noticed)."""
    d = cfg.data
    ident: dict[str, Any] = {"kind": d.kind, "train_split": d.train_split, "val_split": d.val_split,
                             "size": d.size, "fit": d.fit, "options": d.options, "augment_options": d.augment_options}
    info = root / "dataset.json"
    if d.synthetic is not None:
        ident["synthetic"] = json.loads(info.read_text())["synthetic"]
        ident["content"] = folder_digest(root)
    else:
        ident["root"] = str(root.resolve())
        files = {}
        for name in ("dataset.json", f"{d.train_split}.txt", f"{d.val_split}.txt", f"{cfg.compression.calib_split}.txt"):
            p = root / name
            if p.is_file():
                files[name] = file_digest(p)
        ident["files"] = files
    return ident


def _lock(out: Path) -> Path:
    """Take ``OUT/.lock`` (pid inside); refuse when a live process holds it, take over from a dead one."""
    path = out / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            alive = False
            if pid > 0 and pid != os.getpid():
                try:
                    os.kill(pid, 0)
                    alive = True
                except ProcessLookupError:
                    alive = False
                except PermissionError:
                    alive = True
            if alive:
                raise SearchError(f"{out}: another search (pid {pid}) is running in this folder; wait for it or "
                                  f"remove {path} if that process is gone") from None
            path.unlink(missing_ok=True)  # left by a killed search
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return path
    raise SearchError(f"{out}: cannot take the lock {path}")


def _progress(console: Console, enabled: bool) -> Progress:
    """One bar per step and kind of trial: which trial runs, how many remain (cleared when the step ends;
    the per-trial lines stay)."""
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, disable=not enabled, transient=True)


class RMSSearch:
    """One search in ``out`` (see the module docstring). ``executor`` overrides ``cfg.executor``;
    ``progress`` shows rich progress on stderr; ``console`` receives the per-trial lines."""

    def __init__(self, cfg: SearchConfig, out: str | os.PathLike, *, executor: Executor | None = None,
                 progress: bool = True, console: Console | None = None) -> None:
        self.cfg = cfg
        self.out = Path(out)
        self.store = TrialStore(self.out / "trials")
        self._executor = executor
        self._own_executor = executor is None
        self.progress = progress
        self.console = console or Console(stderr=True, quiet=not progress)
        self.data_root = (Path(cfg.data.root) if cfg.data.root is not None else self.out / "data").resolve()
        self.stats = {"run": 0, "cached": 0, "failed": 0}
        self._data_ident: dict[str, Any] | None = None
        self._machine: dict[str, Any] | None = None

    # --- plumbing ------------------------------------------------------------------------------------------
    @property
    def executor(self) -> Executor:
        if self._executor is None:
            e = self.cfg.executor
            self._executor = make_executor(e.kind, workers=e.workers, threads=e.threads, address=e.address)
        return self._executor

    def _log(self, text: str) -> None:
        self.console.print(text, highlight=False, soft_wrap=True)

    def prepare_data(self) -> None:
        """Render the synthetic dataset (completing an interrupted rendering: frames already written are kept),
        refuse a root that holds other data, and check that the splits exist (REL is measured on ``val_split``)."""
        d = self.cfg.data
        root = self.data_root
        if d.synthetic is not None:
            from ..data.synthetic import render_dataset
            from ..utils import parse_size

            s = d.synthetic
            if not (root / "dataset.json").is_file():
                self._log(f"rendering synthetic {s.scene} data ({s.sequences} sequences x {s.frames} frames, "
                          f"{s.size}) into {escape(str(root))}")
            try:
                render_dataset(root, scene=s.scene, sequences=s.sequences, frames=s.frames, size=parse_size(s.size),
                               seed=s.seed, split=s.split, progress=False, resume=True)
            except FileExistsError as err:
                raise SearchError(f"data.root: {err}") from None
        elif not root.exists():
            raise SearchError(f"data.root: {root} does not exist (and no data.synthetic block to render it)")
        from ..data import load_dataset

        for what, split in (("data.val_split", d.val_split), ("data.train_split", d.train_split)):
            try:
                n = len(load_dataset(d.kind, str(root), split=split, **d.options))
            except (FileNotFoundError, ValueError) as err:
                raise SearchError(f"{what}: cannot open split {split!r} of {root}: {err}") from err
            if n == 0:
                hint = (" (the synthetic renderer writes val/test splits only with at least 3 sequences)"
                        if d.synthetic is not None else "")
                raise SearchError(f"{what}: split {split!r} of {root} is empty{hint}")
        self._data_ident = data_identity(self.cfg, root)

    # --- specs ---------------------------------------------------------------------------------------------
    def _base_spec(self, kind: str) -> dict[str, Any]:
        return {"kind": kind, "format": TRIAL_FORMAT, "rtdepth": __version__}

    @staticmethod
    def pretrained_folder(c: CandidateConfig) -> Path | None:
        """The model folder of a candidate's ``pretrained`` (itself, or the ``model/`` of a run folder)."""
        if c.pretrained is None:
            return None
        p = Path(c.pretrained).resolve()
        if (p / "config.json").is_file():
            return p
        if (p / "model" / "config.json").is_file():
            return p / "model"
        raise SearchError(f"candidate {c.display!r}: pretrained {p} is neither a model folder (config.json + "
                          f"model.safetensors) nor a training run folder with model/")

    def _model_ident(self, c: CandidateConfig) -> dict[str, Any]:
        """The model's identity: registry name, options as written, and the digest of pretrained weights."""
        folder = self.pretrained_folder(c)
        return {"name": c.name, "options": c.options, "pretrained": None if folder is None else folder_digest(folder)}

    def _inputs(self, c: CandidateConfig | None = None) -> dict[str, Any]:
        inp: dict[str, Any] = {"data_root": str(self.data_root)}
        folder = None if c is None else self.pretrained_folder(c)
        if folder is not None:
            inp["pretrained"] = str(folder)
        return inp

    def _eval_dict(self) -> dict[str, Any]:
        return self.cfg.eval.model_dump(mode="json")

    def step1_loss(self) -> LossSpec:
        """SigLoss, as Eq. 3 fixes it: the ``sig`` entry of ``losses`` when there is one (its options), else
        the default SigLoss."""
        for loss in self.cfg.losses:
            if loss.name == "sig":
                return loss
        return LossSpec(name="sig", label="SigL")

    def train_trial(self, c: CandidateConfig, recipe: str, loss: LossSpec, step: str,
                    parent: str | None = None) -> Planned:
        spec = {**self._base_spec("train"), "model": self._model_ident(c), "data": self._data_ident,
                "recipe": recipe, "loss": {"name": loss.name, "options": loss.options},
                "training": self.cfg.training.budget_dict(step), "eval": self._eval_dict(), "seed": self.cfg.seed,
                "parent": parent}
        label = c.display if step == "step1" else f"{c.display} {recipe} {loss.display}"
        return Planned(label, trial_hash(spec), spec, self._inputs(c))

    def eval_trial(self, c: CandidateConfig) -> Planned:
        spec = {**self._base_spec("eval"), "model": self._model_ident(c), "data": self._data_ident,
                "eval": self._eval_dict(), "align": c.align}
        return Planned(c.display, trial_hash(spec), spec, self._inputs(c))

    def compress_trial(self, parent: str, scheme: str, align: str | None) -> Planned:
        comp = self.cfg.compression
        spec = {**self._base_spec("compress"), "parent": parent, "scheme": scheme,
                "format": artifact_format(scheme, self.cfg.target.backend),
                "calib": {"split": comp.calib_split, "samples": comp.calib_samples},
                "finetune": None if comp.finetune is None else comp.finetune.model_dump(mode="json"),
                "data": self._data_ident, "eval": self._eval_dict(), "align": align, "seed": self.cfg.seed}
        return Planned(scheme, trial_hash(spec), spec, self._inputs())

    def bench_trial(self, parent: str, label: str) -> Planned:
        if self._machine is None:
            self._machine = machine_fingerprint(self.cfg.target.provider)
        spec = {**self._base_spec("bench"), "parent": parent, "target": self.cfg.target.model_dump(mode="json"),
                "machine": self._machine}
        return Planned(label, trial_hash(spec), spec, {})

    # --- running trials -------------------------------------------------------------------------------------
    def _job(self, p: Planned) -> dict[str, Any]:
        return {"hash": p.hash, "spec": p.spec, "trials_root": str(self.store.root), "inputs": p.inputs}

    def _report_line(self, step: int, p: Planned, rec: Mapping[str, Any], cached: bool) -> None:
        tag = "cached" if cached else f"{rec.get('time_s', 0.0):.1f} s"
        name = escape(f"{p.label} [{p.hash}]")
        if rec.get("status") != "ok":
            self._log(f"  [red]x[/] step {step} {name}: FAILED ({escape(str(rec.get('error')))})")
            return
        figs = []
        if rec.get("kind") == "bench":
            figs.append(f"latency {rec['latency_ms']:.2f} ms ({rec.get('backend')}, {rec.get('threads')} thread(s))")
        else:
            if rec.get("rel") is not None:
                figs.append(f"REL {rec['rel']:.4f}")
            if rec.get("size_bytes") is not None:
                figs.append(f"{rec['size_bytes'] / 1e6:.2f} MB")
        self._log(f"  [green]✓[/] step {step} {name}: {', '.join(figs)} ({tag})")

    def run_trials(self, step: int, title: str, planned: Sequence[Planned], *, in_driver: bool = False) -> dict[str, dict]:
        """Run the ``planned`` trials not yet finished (on the executor, or here one at a time when
        ``in_driver``) and return every trial's record by hash (``status`` ``ok`` or ``failed``)."""
        unique: dict[str, Planned] = {}
        for p in planned:
            unique.setdefault(p.hash, p)
        records: dict[str, dict] = {}
        todo = []
        for h, p in unique.items():
            rec = self.store.load(h)
            if rec is not None:
                records[h] = rec
                self.stats["cached"] += 1
                self._report_line(step, p, rec, cached=True)
            else:
                todo.append(p)
        if not todo:
            return records
        with _progress(self.console, self.progress) as bar:
            task = bar.add_task(f"step {step}/3 {title}", total=len(unique), completed=len(records))

            def show(running: str) -> None:
                left = len(unique) - len(records)
                bar.update(task, description=f"step {step}/3 {title}: {running} ({left} left)")

            if in_driver or self.executor.slots == 1 or self.executor.name == "local":
                for p in todo:
                    show(f"running {p.label}")
                    if in_driver:
                        rec = run_job(self._job(p))
                    else:
                        rec = self._wait_one(self.executor.submit(run_job, self._job(p)), p)
                    records[p.hash] = rec
                    self._finish(step, p, rec)
                    bar.update(task, completed=len(records))
            else:
                pending: dict[Future, Planned] = {}
                try:
                    for p in todo:
                        pending[self.executor.submit(run_job, self._job(p))] = p
                except BrokenProcessPool as err:
                    raise SearchError(f"a worker process died ({err}); rerun the search to resume: finished trials "
                                      f"are kept") from err
                show(f"{min(len(pending), self.executor.slots)} running on {self.executor.name}")
                while pending:
                    done, _ = wait(pending, return_when="FIRST_COMPLETED")
                    for fut in done:
                        p = pending.pop(fut)
                        rec = self._wait_one(fut, p)
                        records[p.hash] = rec
                        self._finish(step, p, rec)
                    bar.update(task, completed=len(records))
                    show(f"{min(len(pending), self.executor.slots)} running on {self.executor.name}")
        return records

    def _wait_one(self, fut: Future, p: Planned) -> dict:
        try:
            rec = fut.result()
        except BrokenProcessPool as err:
            raise SearchError(f"a worker process died while running trial {p.label} [{p.hash}] (out of memory, "
                              f"killed, or a script without the `if __name__ == '__main__':` guard that the spawn "
                              f"pool needs); rerun the search to resume: finished trials are kept") from err
        except Exception as err:  # noqa: BLE001 - an executor-level failure (e.g. a lost Ray task)
            rec = self.store.fail(p.hash, f"{type(err).__name__}: {err}")
        if rec.get("status") == "ok" and self.store.load(p.hash) is None:
            # a remote worker that wrote elsewhere: keep the record here too (its files stay on the worker's
            # disk, which is why a multi-machine search needs OUT on shared storage)
            self.store.dir(p.hash).mkdir(parents=True, exist_ok=True)
            rec = self.store.save(p.hash, {k: v for k, v in rec.items() if k != "hash"})
        return rec

    def _finish(self, step: int, p: Planned, rec: Mapping[str, Any]) -> None:
        if rec.get("status") == "ok":
            self.stats["run"] += 1
        else:
            self.stats["failed"] += 1
        self._report_line(step, p, rec, cached=False)

    # --- the three steps ------------------------------------------------------------------------------------
    def step1(self) -> dict[str, Any]:
        cfg = self.cfg
        self._log(f"[bold]step 1/3[/] base model: {len(cfg.candidates)} candidate(s), REL <= gamma = "
                  f"{cfg.budgets.gamma:g}, minimise latency ({cfg.target.backend}, {cfg.target.threads} thread(s))")
        loss = self.step1_loss()
        planned = [self.train_trial(c, "ori", loss, "step1") if c.train else self.eval_trial(c)
                   for c in cfg.candidates]
        recs = self.run_trials(1, "base models", planned)
        benches = {p.hash: self.bench_trial(p.hash, p.label) for p in planned if recs[p.hash].get("status") == "ok"}
        brecs = self.run_trials(1, "latency", list(benches.values()), in_driver=True)
        rows, options = [], []
        for i, (c, p) in enumerate(zip(cfg.candidates, planned)):
            rec = recs[p.hash]
            b = brecs.get(benches[p.hash].hash) if p.hash in benches else None
            ok = rec.get("status") == "ok" and b is not None and b.get("status") == "ok"
            row = {"label": c.display, "model": c.name, "options": c.options, "train": c.train, "hash": p.hash,
                   "status": "ok" if ok else "failed", "error": rec.get("error") or (b or {}).get("error"),
                   "rel": rec.get("rel"), "metrics": rec.get("metrics"), "size_bytes": rec.get("size_bytes"),
                   "params": rec.get("params"), "latency_ms": (b or {}).get("latency_ms"),
                   "latency": (b or {}).get("latency"), "backend": (b or {}).get("backend"),
                   "macs": (b or {}).get("macs"), "bench_hash": benches[p.hash].hash if p.hash in benches else None}
            rows.append(row)
            options.append(Option(p.hash, c.display, row["rel"], row["latency_ms"], row["size_bytes"], i, row["status"]))
        sel = select_base(options, cfg.budgets.gamma, cfg.budgets.tau_ms)
        for row in rows:
            row["checks"] = sel.checks[row["hash"]]
        self._log(("[green]" if sel.feasible else "[yellow]") + escape(sel.message) + "[/]")
        return {"selection": sel.to_dict(), "trials": rows}

    def step2(self, s1: dict[str, Any]) -> dict[str, Any]:
        cfg = self.cfg
        sel1 = s1["selection"]
        best_row = next(r for r in s1["trials"] if r["hash"] == sel1["chosen"])
        best = next(c for c in cfg.candidates if c.display == best_row["label"])
        if not best.train:
            msg = (f"step 2: skipped - B* = {best.display} is evaluated without training (train: false); "
                   f"W* = its weights, no recipe or loss is chosen")
            self._log("[yellow]" + escape(msg) + "[/]")
            sel = Selection(2, sel1["chosen"], True, "skipped", msg)
            return {"model": best.display, "skipped": True, "selection": sel.to_dict(), "trials": [], "grid": {}}
        models = [best] if cfg.step2_models == "best" else [c for c in cfg.candidates if c.train]
        self._log(f"[bold]step 2/3[/] recipe x loss: {len(cfg.recipes)} recipe(s) x {len(cfg.losses)} loss(es) "
                  f"for {', '.join(m.display for m in models)} (init: {cfg.step2_init}); minimise REL")
        step1_hash = {r["label"]: r["hash"] for r in s1["trials"]}
        plan: list[tuple[CandidateConfig, str, LossSpec, Planned]] = []
        for m in models:
            parent = step1_hash[m.display] if cfg.step2_init == "step1" else None
            for recipe in cfg.recipes:
                for loss in cfg.losses:
                    plan.append((m, recipe, loss, self.train_trial(m, recipe, loss, "step2", parent=parent)))
        recs = self.run_trials(2, "recipes x losses", [p for *_, p in plan])
        rows, options, grid = [], [], {}
        for m, recipe, loss, p in plan:
            rec = recs[p.hash]
            row = {"model": m.display, "recipe": recipe, "loss": loss.display, "loss_name": loss.name,
                   "hash": p.hash, "status": rec.get("status"), "error": rec.get("error"), "rel": rec.get("rel"),
                   "metrics": rec.get("metrics"), "parent": p.spec["parent"]}
            rows.append(row)
            grid.setdefault(m.display, {}).setdefault(recipe, {})[loss.display] = row["rel"]
            if m.display == best.display:
                options.append(Option(p.hash, f"{recipe} / {loss.display}", row["rel"], order=len(options),
                                      status=row["status"] or "failed"))
        sel = select_recipe(options, cfg.budgets.gamma)
        for row in rows:
            row["checks"] = sel.checks.get(row["hash"])
        self._log(("[green]" if sel.feasible else "[red]") + escape(sel.message) + "[/]")
        return {"model": best.display, "skipped": False, "selection": sel.to_dict(), "trials": rows, "grid": grid}

    def step3(self, s1: dict[str, Any], s2: dict[str, Any]) -> dict[str, Any]:
        cfg = self.cfg
        parent = s2["selection"]["chosen"]
        best = next(c for c in cfg.candidates if c.display == s2["model"])
        tau = "none" if cfg.budgets.tau_ms is None else f"{cfg.budgets.tau_ms:g} ms"
        size = "" if cfg.budgets.size_mb is None else f", size <= {cfg.budgets.size_mb:g} MB"
        self._log(f"[bold]step 3/3[/] compression: {len(cfg.schemes)} scheme(s) of W* {escape(f'[{parent}]')}; REL <= "
                  f"{cfg.budgets.gamma:g}, latency <= {tau}{size}; minimise size")
        planned = [self.compress_trial(parent, s, best.align) for s in cfg.schemes]
        recs = self.run_trials(3, "compression", planned)
        benches = {p.hash: self.bench_trial(p.hash, p.label) for p in planned if recs[p.hash].get("status") == "ok"}
        brecs = self.run_trials(3, "latency", list(benches.values()), in_driver=True)
        rows, options = [], []
        for i, p in enumerate(planned):
            rec = recs[p.hash]
            b = brecs.get(benches[p.hash].hash) if p.hash in benches else None
            ok = rec.get("status") == "ok" and b is not None and b.get("status") == "ok"
            row = {"scheme": p.label, "hash": p.hash, "status": "ok" if ok else "failed",
                   "error": rec.get("error") or (b or {}).get("error"), "rel": rec.get("rel"),
                   "metrics": rec.get("metrics"), "size_bytes": rec.get("size_bytes"), "format": rec.get("format"),
                   "precision": rec.get("precision"), "latency_ms": (b or {}).get("latency_ms"),
                   "latency": (b or {}).get("latency"), "backend": (b or {}).get("backend"),
                   "artifact": rec.get("artifact"), "bench_hash": benches[p.hash].hash if p.hash in benches else None}
            rows.append(row)
            options.append(Option(p.hash, p.label, row["rel"], row["latency_ms"], row["size_bytes"], i, row["status"]))
        sel = select_compression(options, cfg.budgets.gamma, cfg.budgets.tau_ms, cfg.budgets.size_mb)
        for row in rows:
            row["checks"] = sel.checks[row["hash"]]
        self._log(("[green]" if sel.feasible else "[yellow]") + escape(sel.message) + "[/]")
        return {"parent": parent, "selection": sel.to_dict(), "trials": rows}

    # --- the whole search -----------------------------------------------------------------------------------
    def _write_final(self, s3: dict[str, Any]) -> str | None:
        """Copy Q*'s artifact to ``OUT/final/`` (via a temporary folder, renamed into place)."""
        from ..deploy.artifact import ARTIFACT_NAME, read_artifact, write_artifact

        chosen = s3["selection"]["chosen"]
        if chosen is None:
            return None
        from .jobs import resolve_model_path

        src = resolve_model_path(self.store.root, chosen)
        tmp = self.out / ".final.tmp"
        final = self.out / "final"
        if tmp.exists():
            shutil.rmtree(tmp)
        scheme = next(r["scheme"] for r in s3["trials"] if r["hash"] == chosen)
        if src.is_dir() and (src / ARTIFACT_NAME).is_file():
            shutil.copytree(src, tmp)
        elif src.is_dir():  # a plain model folder: describe it as a torch artifact
            from ..models import load_model

            tmp.mkdir(parents=True)
            shutil.copytree(src, tmp / "model")
            write_artifact(tmp, format="torch", scheme=scheme, model=load_model(tmp / "model"),
                           source_model=str(src), precision=read_artifact(src).precision)
        else:  # an ONNX file (and its sidecar): wrap it in an artifact folder
            tmp.mkdir(parents=True)
            shutil.copy2(src, tmp / "model.onnx")
            info = read_artifact(src)
            write_artifact(tmp, format="onnx", scheme=info.scheme, precision=info.precision, file="model.onnx",
                           source_model=info.source_model, calibration=info.calibration, input_size=info.input_size,
                           min_depth=info.min_depth, max_depth=info.max_depth, output_kind=info.output_kind)
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        return "final"

    def run(self) -> dict[str, Any]:
        """Run (or resume) the search; returns the content of ``OUT/result.json``."""
        t0 = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        lock = _lock(self.out)
        try:
            write_bytes_atomic(self.out / "search.yaml",
                               yaml.safe_dump(config_to_dict(self.cfg), sort_keys=False).encode())
            self.prepare_data()
            try:
                s1 = self.step1()
                if s1["selection"]["chosen"] is None:
                    raise SearchError(s1["selection"]["message"] + self._errors(s1["trials"]))
                s2 = self.step2(s1)
                if s2["selection"]["chosen"] is None:
                    raise SearchError(s2["selection"]["message"] + self._errors(s2["trials"]))
                s3 = self.step3(s1, s2)
            finally:
                if self._own_executor and self._executor is not None:
                    self._executor.shutdown()
                    self._executor = None
            final = self._write_final(s3)
            result = self._result(s1, s2, s3, final, time.perf_counter() - t0)
            write_json_atomic(self.out / "result.json", result)
            from .report import write_report

            write_report(result, self.out)
            return result
        finally:
            lock.unlink(missing_ok=True)

    @staticmethod
    def _errors(rows: Sequence[Mapping[str, Any]]) -> str:
        errs = [f"{r.get('label') or r.get('recipe') or r.get('scheme')}: {r['error']}" for r in rows if r.get("error")]
        return ("; errors: " + "; ".join(errs)) if errs else ""

    def _result(self, s1: dict, s2: dict, s3: dict, final: str | None, wall: float) -> dict[str, Any]:
        sel1, sel2, sel3 = s1["selection"], s2["selection"], s3["selection"]
        b = next(r for r in s1["trials"] if r["hash"] == sel1["chosen"])
        d = l_ = None
        if not s2["skipped"]:
            r2 = next(r for r in s2["trials"] if r["hash"] == sel2["chosen"])
            d, l_ = r2["recipe"], r2["loss"]
        q = next((r for r in s3["trials"] if r["hash"] == sel3["chosen"]), None)
        infeasible = [f"step {s['step']}" for s in (sel1, sel2, sel3) if not s["feasible"]]
        choice = {"B*": b["label"], "D*": d, "L*": l_, "Q*": q["scheme"] if q else None,
                  "feasible": not infeasible, "infeasible_steps": infeasible, "artifact": final,
                  "rel": q["rel"] if q else None, "latency_ms": q["latency_ms"] if q else None,
                  "size_bytes": q["size_bytes"] if q else None}
        return {
            "format": RESULT_FORMAT, "name": self.cfg.name, "rtdepth": __version__,
            "budgets": self.cfg.budgets.model_dump(mode="json"), "target": self.cfg.target.model_dump(mode="json"),
            "machine": self._machine, "eval": self._eval_dict(), "data": self._data_ident,
            "choice": choice, "steps": {"1": s1, "2": s2, "3": s3},
            "trials": dict(self.stats), "wall_s": wall, "config": config_to_dict(self.cfg),
        }


def run_search(cfg: SearchConfig, out: str | os.PathLike, *, executor: Executor | None = None,
               progress: bool = True, console: Console | None = None) -> dict[str, Any]:
    """Run (or resume) the RMS search of ``cfg`` in ``out``; returns ``result.json``'s content."""
    return RMSSearch(cfg, out, executor=executor, progress=progress, console=console).run()
