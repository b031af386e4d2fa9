"""The training loop: one :class:`Trainer` a reader can follow top to bottom (monodepth2 style).

``Trainer(cfg).train()`` does, per epoch: set the epoch on the sampler and the dataset (so shuffling,
augmentation and crops are keyed by (seed, epoch, index)), run the optimisation steps (autocast + GradScaler
on CUDA, gradient clipping, a per-step scheduler), validate with :func:`rtdepth.engine.evaluate`, keep the
best weights by ``train.best_metric``, and write ``checkpoint.pt`` atomically. With ``resume=True`` it
reloads that checkpoint — weights, optimiser, scheduler, scaler, epoch, step, best metric and every RNG
(Python, NumPy, torch, CUDA, the DataLoader's generator) — and continues exactly: on CPU with a fixed seed
the resumed loss curve equals the uninterrupted one.

Under ``torchrun`` each process trains on its shard (``DistributedSampler``), gradients are averaged by DDP,
``train.batch_size`` is the global batch (split evenly over processes), and rank 0 alone validates, logs and
writes files; the validation metrics are broadcast to every rank.

With ``train.ema`` the loop keeps an exponential moving average of the weights and BatchNorm statistics
(:class:`torch.optim.swa_utils.AveragedModel`, timm's ``ModelEma`` warm-up ``β_t = min(β, (1+t)/(10+t))``);
validation, the best/last models and ``metrics.json`` then describe the average, which smooths the step-to-step
noise of the last weights (not a slow drift: docs/BENCHMARKS.md). The checkpoint holds both.

With ``train.teacher`` a frozen depth model labels every batch and the loss mixes its depth with the ground
truth (:mod:`rtdepth.engine.distill`).

The run folder: ``config.yaml`` (resolved), ``log.csv``, ``tb/`` (TensorBoard, when installed),
``checkpoint.pt``, ``model/`` (best weights, ``save_pretrained``), ``last/`` and ``metrics.json``.

In-process fine-tuning (e.g. between pruning steps, :mod:`rtdepth.deploy.finetune`) uses the same loop:
``Trainer(cfg, model=m, train_set=ds, callbacks=[...], files=False)`` trains an existing model on a dataset
of contract samples, calls each :class:`TrainCallback` after the backward pass and after the optimiser step
(where pruning keeps its masks), and writes no run folder.
"""

from __future__ import annotations

import csv
import math
import random
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler

from ..metrics import DEPTH_KEYS, STRUCTURE_KEYS
from ..utils import atomic_path, load_torch_file, parse_size, seed_everything, write_json_atomic
from .config import RunConfig, config_to_dict, save_config
from .data import build_train_dataset, collate_samples, fit_train_dataset, open_split, prepare_data, valid_mask
from .distributed import DistInfo, all_reduce_mean, barrier, broadcast_object, init_distributed
from .evaluate import evaluate
from .distill import Teacher, distill_loss, teacher_mask
from .finetune import init_model_spec, load_init_encoder, load_init_weights, median_depth
from .optim import build_optimizer, build_scheduler
from .progress import console, make_progress

CHECKPOINT_NAME = "checkpoint.pt"
CHECKPOINT_FORMAT = 1
BASE_METRICS = DEPTH_KEYS  # the validation metrics logged to log.csv (val_<key>)
STRUCTURE_METRICS = STRUCTURE_KEYS


class BestTracker:
    """Remember the best value of one metric (``mode`` ``"min"`` or ``"max"``) and the epoch it came from."""

    def __init__(self, metric: str, mode: str = "min") -> None:
        if mode not in ("min", "max"):
            raise ValueError(f"best mode must be 'min' or 'max', got {mode!r}")
        self.metric, self.mode = metric, mode
        self.value: float | None = None
        self.epoch: int | None = None
        self.metrics: dict[str, Any] | None = None

    def update(self, epoch: int, metrics: dict[str, Any]) -> bool:
        """Record ``metrics`` of ``epoch``; ``True`` when it is strictly better than every earlier one."""
        if self.metric not in metrics:
            raise KeyError(f"train.best_metric {self.metric!r} is not among the validation metrics "
                           f"{sorted(k for k, v in metrics.items() if isinstance(v, (int, float)))}")
        value = float(metrics[self.metric])
        if math.isnan(value):
            return False
        better = self.value is None or (value < self.value if self.mode == "min" else value > self.value)
        if better:
            self.value, self.epoch, self.metrics = value, int(epoch), dict(metrics)
        return better

    def state_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "mode": self.mode, "value": self.value, "epoch": self.epoch,
                "metrics": self.metrics}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.value, self.epoch, self.metrics = state["value"], state["epoch"], state["metrics"]


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto`` → ``cuda:LOCAL_RANK`` when CUDA is available, else CPU."""
    if name == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"train.device={name} but CUDA is not available")
    if name == "cuda":
        return torch.device(f"cuda:{local_rank}")
    return torch.device(name)


def _rng_state() -> dict[str, Any]:
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"].cpu())
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])


def _seed_worker(worker_id: int) -> None:
    """Each DataLoader worker seeds Python and NumPy from its torch seed (itself from the loader's generator)."""
    seed = torch.initial_seed() % 2**32
    random.seed(seed)
    np.random.seed(seed)


class CsvLog:
    """``log.csv``: one row per logged step (phase ``train``) and one per validation (phase ``val``)."""

    def __init__(self, path: Path, metric_keys: tuple[str, ...], resume_step: int | None) -> None:
        self.path = path
        self.fields = ["epoch", "step", "phase", "loss", "lr", *metric_keys]
        rows: list[dict[str, str]] = []
        if resume_step is not None and path.is_file():
            with path.open(newline="") as f:  # keep what the checkpoint covers, drop the rest
                rows = [r for r in csv.DictReader(f) if r.get("step", "").isdigit()
                        and int(r["step"]) <= resume_step]
        with atomic_path(path) as tmp:
            with tmp.open("w", newline="") as f:
                writer = csv.DictWriter(f, self.fields, extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)
        self._file = path.open("a", newline="")
        self._writer = csv.DictWriter(self._file, self.fields, extrasaction="ignore")

    def write(self, row: dict[str, Any]) -> None:
        self._writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in self.fields})
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class TrainCallback:
    """Hooks into every optimisation step; subclass and override what you need (both default to nothing)."""

    def after_backward(self, trainer: "Trainer") -> None:
        """Gradients are computed (before clipping and the optimiser step)."""

    def after_step(self, trainer: "Trainer") -> None:
        """The optimiser (and scheduler) stepped."""


class Trainer:
    """Train ``cfg.model`` on ``cfg.data`` as configured; see the module docstring for what it writes.

    ``model`` and ``train_set`` replace what ``cfg.model`` / ``cfg.data`` would build (the model is trained as
    given: no ``model.init`` and no output initialisation); ``files=False`` writes no run folder.
    """

    def __init__(self, cfg: RunConfig, *, resume: bool = False, progress: bool = True, verbose: bool = True,
                 model: torch.nn.Module | None = None, train_set: Any = None,
                 callbacks: Sequence[TrainCallback] = (), files: bool = True) -> None:
        self.cfg = cfg
        t = cfg.train
        if resume and (model is not None or not files):
            raise ValueError("resume continues a run folder: it cannot be combined with a given model or files=False")
        self.callbacks = tuple(callbacks)
        self.files = files
        want_cuda = t.device.startswith("cuda") or (t.device == "auto" and torch.cuda.is_available())
        self.dist: DistInfo = init_distributed("cuda" if want_cuda else "cpu")
        self.device = resolve_device(t.device, self.dist.local_rank)
        if self.device.type == "cuda":
            torch.cuda.set_device(self.device)
        self.progress = progress and self.dist.is_main
        self.verbose = verbose and self.dist.is_main  # one summary line per epoch
        self.out = Path(cfg.out)
        ckpt = self.out / CHECKPOINT_NAME
        if resume and not ckpt.is_file():
            raise FileNotFoundError(f"--resume: no {ckpt} to resume from")
        if files and not resume and ckpt.is_file():
            raise FileExistsError(f"{self.out} already holds a run ({ckpt}); pass --resume to continue it or "
                                  f"choose another out=DIR")
        seed_everything(t.seed)

        # --- data -------------------------------------------------------------------------------------
        if self.dist.is_main and train_set is None:
            prepare_data(cfg.data, progress=self.progress)
        barrier()
        from ..models import create_model

        init_folder = None
        if model is not None:
            self.model = model.to(self.device)
            cfg.model.name = getattr(model, "model_name", None) or type(model).__name__
        elif cfg.model.init is not None:  # fine-tuning: the source's architecture, its options under the config's
            name = cfg.model.name if "name" in cfg.model.model_fields_set else None
            init_folder, name, options = init_model_spec(cfg.model.init, name, cfg.model.options)
            cfg.model.name, cfg.model.options = name, options  # config.yaml records the resolved model
        if model is None:
            try:
                self.model = create_model(cfg.model.name, **cfg.model.options).to(self.device)
            except (KeyError, ValueError, TypeError) as err:  # a KeyError's str() quotes its message
                raise ValueError(f"model: {err.args[0] if isinstance(err, KeyError) and err.args else err}") \
                    from err
        size = parse_size(cfg.data.size) if cfg.data.size else tuple(self.model.input_size)
        if train_set is None:
            self.train_set = build_train_dataset(cfg.data, size, seed=t.seed)
        else:
            if len(train_set) == 0:
                raise ValueError("train_set: the dataset is empty")
            self.train_set = fit_train_dataset(train_set, cfg.data, size, seed=t.seed)
        self.init_depth: float | None = None
        self.encoder_transfer: dict[str, Any] | None = None
        if not resume and model is None:
            if cfg.model.init_encoder is not None:
                self.encoder_transfer = load_init_encoder(self.model, cfg.model.init_encoder, self.verbose)
            if init_folder is not None:
                load_init_weights(self.model, init_folder)
            elif cfg.model.init_depth != "range":
                d0 = (median_depth(open_split(cfg.data, cfg.data.train_split)) if cfg.model.init_depth == "data"
                      else float(cfg.model.init_depth))
                self.init_depth = d0
                self.model.init_output(d0)
        if t.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.ema = build_ema(self.model, t.ema) if t.ema is not None else None
        self.teacher = Teacher(t.teacher, self.device) if t.teacher is not None else None
        self.val_set = open_split(cfg.data, cfg.data.val_split) if cfg.data.val_split else None
        if t.batch_size % self.dist.world_size:
            raise ValueError(f"train.batch_size={t.batch_size} is not divisible by the {self.dist.world_size} "
                             f"processes")
        self.sampler = DistributedSampler(self.train_set, num_replicas=self.dist.world_size, rank=self.dist.rank,
                                          shuffle=True, seed=t.seed, drop_last=False)
        self.loader_generator = torch.Generator().manual_seed(t.seed)
        self.loader = DataLoader(self.train_set, batch_size=t.batch_size // self.dist.world_size,
                                 sampler=self.sampler, num_workers=t.num_workers, collate_fn=collate_samples,
                                 drop_last=t.drop_last and len(self.sampler) >= t.batch_size // self.dist.world_size,
                                 pin_memory=self.device.type == "cuda", generator=self.loader_generator,
                                 worker_init_fn=_seed_worker)
        self.steps_per_epoch = len(self.loader)
        if t.max_steps_per_epoch is not None:
            self.steps_per_epoch = min(self.steps_per_epoch, t.max_steps_per_epoch)
        if self.steps_per_epoch == 0:
            raise ValueError(f"data: the training split has {len(self.train_set)} samples, fewer than one batch")
        if t.max_steps is not None:  # a budget in steps: as many epochs as it needs, the last one cut short
            t.epochs = math.ceil(t.max_steps / self.steps_per_epoch)

        # --- loss, optimisation -----------------------------------------------------------------------
        from ..losses import create_loss

        try:
            self.loss_fn = create_loss(cfg.loss.name, **cfg.loss.options).to(self.device)
        except (KeyError, ValueError, TypeError) as err:
            raise ValueError(f"loss: {err}") from err
        self.net = (DistributedDataParallel(self.model,
                                            device_ids=[self.device.index] if self.device.type == "cuda" else None,
                                            find_unused_parameters=t.find_unused_parameters)
                    if self.dist.enabled else self.model)
        self.optimizer = build_optimizer(self.model, cfg.optim)
        self.train_time = 0.0  # seconds of data + compute, summed per step (and over resumed sessions)
        self._last_step_s = 0.0  # the last step's seconds: what the next one is expected to cost
        self.scheduler = build_scheduler(self.optimizer, cfg.sched, self.total_steps, self.steps_per_epoch,
                                         progress=self.progress_at if t.max_time_s is not None else None)
        if self.device.type == "cuda" and t.amp:
            self.amp_dtype: torch.dtype | None = torch.float16 if t.amp_dtype == "float16" else torch.bfloat16
        elif self.device.type == "cpu" and t.cpu_bf16:
            self.amp_dtype = torch.bfloat16
        else:
            self.amp_dtype = None
        self.scaler = torch.amp.GradScaler(self.device.type, enabled=self.amp_dtype is torch.float16)
        self.best = BestTracker(t.best_metric, t.best_mode)

        # --- state that a checkpoint restores -----------------------------------------------------------
        self.epoch = 0  # epochs completed
        self.step = 0   # optimisation steps completed
        self.samples_seen = 0
        self.last_metrics: dict[str, Any] | None = None
        self.step_losses: list[float] = []  # this session's per-step (rank-averaged) losses
        self.epoch_stats: list[dict[str, float]] = []  # data-wait vs compute time per epoch
        self.resumed = resume
        if resume:
            self.load_checkpoint(ckpt)
        self.metric_keys = BASE_METRICS + (STRUCTURE_METRICS if cfg.eval.structure else ())
        self._csv: CsvLog | None = None
        self._tb: Any = None

    @property
    def eval_model(self) -> torch.nn.Module:
        """The weights that are validated and saved: the moving average with ``train.ema``, else the model."""
        return self.ema.module if self.ema is not None else self.model

    @property
    def total_steps(self) -> int:
        """Optimisation steps of the whole run (``train.max_steps``, else epochs × steps per epoch)."""
        full = self.cfg.train.epochs * self.steps_per_epoch
        return min(full, self.cfg.train.max_steps) if self.cfg.train.max_steps is not None else full

    def progress_at(self, step: int) -> float:
        """The fraction of the run done after ``step`` steps: ``max(step / T, train_time / max_time_s)`` with a
        time budget (the schedule's ``t/T``), else ``step / T``."""
        done = min(step, self.total_steps) / self.total_steps
        limit = self.cfg.train.max_time_s
        return max(done, min(1.0, self.train_time / limit)) if limit is not None else done

    @property
    def out_of_time(self) -> bool:
        """With ``train.max_time_s``: the next step, costing what the last one did, would end beyond the budget
        (the checkpoint keeps the last step's time, so a resumed run decides as the uninterrupted one)."""
        limit = self.cfg.train.max_time_s
        return limit is not None and self.train_time + self._last_step_s > limit

    @property
    def finished(self) -> bool:
        """Every epoch (or ``max_steps``) trained, or the time budget spent."""
        return self.epoch == self.cfg.train.epochs or self.step >= self.total_steps or self.out_of_time

    # --- the loop --------------------------------------------------------------------------------------
    def train(self, stop_after_epoch: int | None = None) -> dict[str, Any]:
        """Train up to ``train.epochs`` (or stop after epoch ``stop_after_epoch``, as an interruption would)."""
        cfg = self.cfg
        if self.dist.is_main and self.files:
            self._open_logs()
        try:
            val_at_start = cfg.train.val_at_start if cfg.train.val_at_start is not None else cfg.model.init is not None
            if val_at_start and self.epoch == 0 and self.val_set is not None and not self.resumed:
                metrics = self.validate()  # epoch 0: the starting weights (the source model's when fine-tuning)
                improved = self.best.update(0, metrics)
                if self.dist.is_main:
                    self._end_of_epoch_log(float("nan"), metrics, improved)
                    if improved and self.files:
                        self.eval_model.save_pretrained(self.out / "model")
            for epoch in range(self.epoch, cfg.train.epochs):
                if self.finished:  # a resumed run whose time budget was spent
                    break
                mean_loss = self.train_epoch(epoch)
                self.epoch = epoch + 1
                metrics = None
                last = self.finished
                if self.val_set is not None and (self.epoch % cfg.train.val_every == 0 or last):
                    metrics = self.validate()
                improved = self.best.update(self.epoch, metrics) if metrics is not None else False
                if self.dist.is_main:
                    self._end_of_epoch_log(mean_loss, metrics, improved)
                    if self.files:
                        if improved:
                            self.eval_model.save_pretrained(self.out / "model")
                        self.save_checkpoint(self.out / CHECKPOINT_NAME)
                elif self.files:
                    self._gather_rng()  # matches rank 0's all-gather inside save_checkpoint
                barrier()
                if last or (stop_after_epoch is not None and self.epoch >= stop_after_epoch):
                    break
            summary = self._summary()
            if self.dist.is_main and self.files and self.finished:
                if self.best.epoch is None:  # never validated: the model is the last weights
                    self.eval_model.save_pretrained(self.out / "model")
                if cfg.train.save_last:
                    self.eval_model.save_pretrained(self.out / "last")
                write_json_atomic(self.out / "metrics.json", summary)
            barrier()
            return summary
        finally:
            self._close_logs()

    def train_epoch(self, epoch: int) -> float:
        """One pass over the training shard; returns the mean (rank-averaged) loss of its steps."""
        t = self.cfg.train
        self.sampler.set_epoch(epoch)
        if hasattr(self.train_set, "set_epoch"):
            self.train_set.set_epoch(epoch)
        self.net.train()
        if t.freeze_bn:  # keep the pretrained statistics: BatchNorm normalises with them (its affine still learns)
            for m in self.model.modules():
                if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
                    m.eval()
        data_time = compute_time = 0.0
        total, n = 0.0, 0
        steps = min(self.steps_per_epoch, self.total_steps - self.step)  # the last epoch of max_steps is shorter
        with make_progress(self.progress) as bar:
            task = bar.add_task(f"epoch {epoch + 1}/{t.epochs}", total=steps)
            it = iter(self.loader)
            for _ in range(steps):
                if self.out_of_time:
                    break
                t0 = time.perf_counter()
                batch = next(it)
                t1 = time.perf_counter()
                loss = self.train_step(batch)
                t2 = time.perf_counter()
                data_time += t1 - t0
                compute_time += t2 - t1
                step_s = t2 - t0
                if t.max_time_s is not None and self.dist.enabled:  # one clock (rank 0's): the same stop and lr
                    step_s = float(broadcast_object(step_s))
                self._last_step_s = step_s
                self.train_time += step_s
                self.step += 1
                self.samples_seen += batch["image"].shape[0] * self.dist.world_size
                self.step_losses.append(loss)
                total, n = total + loss, n + 1
                if self.dist.is_main and self.step % t.log_every == 0:
                    self._log_step(epoch + 1, loss)
                bar.update(task, advance=1, description=f"epoch {epoch + 1}/{t.epochs} loss {loss:.4f}")
            del it
        self.epoch_stats.append({"epoch": epoch + 1, "data_time": data_time, "compute_time": compute_time,
                                 "steps": n, "samples": n * self.loader.batch_size * self.dist.world_size})
        return total / max(n, 1)

    def train_step(self, batch: dict[str, Any]) -> float:
        """Forward, masked loss, backward (scaled), clip, optimiser and scheduler step; returns the loss."""
        image = batch["image"].to(self.device, non_blocking=True)
        if self.cfg.train.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)
        depth = batch["depth"].to(self.device, non_blocking=True)
        mask = valid_mask(depth, batch["meta"])
        focal = None  # the canonical-camera transform: the model predicts d·f_c/f, maps it back with f
        if getattr(self.model, "canonical_focal", None) is not None and "K" in batch:
            focal = batch["K"][:, 0, 0].to(self.device, dtype=torch.float32)
        with torch.autocast(self.device.type, dtype=self.amp_dtype or torch.float32,
                            enabled=self.amp_dtype is not None):
            pred = self.net(image) if focal is None else self.net(image, focal)
        if self.teacher is None:
            loss = self.loss_fn(pred.float(), depth, mask)
        else:
            target = self.teacher(image, batch.get("K"))
            loss = distill_loss(self.loss_fn, pred.float(), depth, mask, target, teacher_mask(target, batch["meta"]),
                                self.cfg.train.teacher_weight)
        if not torch.isfinite(loss) and not self.scaler.is_enabled():
            names = [m.get("name") for m in batch["meta"]]
            raise FloatingPointError(f"non-finite loss {loss.item()} at epoch {self.epoch + 1}, step "
                                     f"{self.step + 1} (samples {names}); lower optim.lr or set train.grad_clip")
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        for cb in self.callbacks:
            cb.after_backward(self)
        if self.cfg.train.grad_clip is not None:
            self.scaler.unscale_(self.optimizer)
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.train.grad_clip)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        if self.scheduler is not None:
            self.scheduler.step()
        for cb in self.callbacks:
            cb.after_step(self)
        if self.ema is not None:  # after the callbacks, so the average sees e.g. pruning's masked weights
            self.ema.update_parameters(self.model)
        value = loss.detach()
        if self.dist.enabled:
            value = all_reduce_mean(value)
        return float(value.item())

    def validate(self) -> dict[str, Any]:
        """Metrics of the current weights on the validation split (computed on rank 0, sent to all)."""
        metrics = None
        if self.dist.is_main:
            e = self.cfg.eval
            metrics = evaluate(self.eval_model, self.val_set, protocol=e.protocol, align=e.align,
                               structure=e.structure,
                               batch_size=e.batch_size or max(1, self.cfg.train.batch_size // self.dist.world_size),
                               min_depth=e.min_depth, max_depth=e.max_depth, num_workers=self.cfg.train.num_workers,
                               progress=self.progress, description=f"val {self.epoch}")
        metrics = broadcast_object(metrics)
        self.last_metrics = metrics
        return metrics

    # --- checkpoints -------------------------------------------------------------------------------------
    def _gather_rng(self) -> list[dict[str, Any]]:
        state = _rng_state()
        state["loader"] = self.loader_generator.get_state()
        if not self.dist.enabled:
            return [state]
        states: list[Any] = [None] * self.dist.world_size
        torch.distributed.all_gather_object(states, state)
        return states

    def save_checkpoint(self, path: Path) -> None:
        """Everything needed to continue exactly, written atomically (rank 0 gathers every rank's RNG)."""
        rng = self._gather_rng()
        state = {
            "format": CHECKPOINT_FORMAT, "config": config_to_dict(self.cfg), "epoch": self.epoch, "step": self.step,
            "model": self.model.state_dict(), "loss": self.loss_fn.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict() if self.scheduler is not None else None,
            "scaler": self.scaler.state_dict(), "best": self.best.state_dict(), "rng": rng,
            "world_size": self.dist.world_size, "train_time": self.train_time, "samples_seen": self.samples_seen,
            "last_step_s": self._last_step_s, "last_metrics": self.last_metrics,
            "ema": self.ema.state_dict() if self.ema is not None else None,
        }
        with atomic_path(path) as tmp:
            torch.save(state, tmp)

    def load_checkpoint(self, path: Path) -> None:
        state = load_torch_file(path, "checkpoint")
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not an rtdepth checkpoint (format {CHECKPOINT_FORMAT})")
        saved, now = state["config"], config_to_dict(self.cfg)
        was, is_ = (saved.get("model") or {}).get("name"), (now.get("model") or {}).get("name")
        if was != is_:
            raise ValueError(f"{path}: the checkpoint trained model.name={was!r}, the config asks for {is_!r}; "
                             f"resume with model.name={was} or start a new run in another out=DIR")
        changed = sorted(f"{s}.{k}" for s in now if isinstance(now[s], dict)
                         for k in now[s] if saved.get(s, {}).get(k) != now[s][k])
        if changed and self.dist.is_main:
            console.print(f"[yellow]warning:[/] resuming with a config that differs from the checkpoint's in "
                          f"{changed}; the run will not equal an uninterrupted one")
        try:
            self.model.load_state_dict(state["model"])
        except RuntimeError as err:  # same model, other options (width, refine…): one line, not 240
            first = str(err).splitlines()[1:2] or [str(err)[:200]]
            raise ValueError(f"{path}: the checkpoint's weights do not fit model {is_!r} with options "
                             f"{now['model'].get('options')} ({first[0].strip()}); resume with the checkpoint's "
                             f"model options {saved['model'].get('options')}") from None
        if self.ema is not None:
            if state.get("ema") is None:
                raise ValueError(f"{path}: the checkpoint was trained without train.ema; resume without it or "
                                 f"start a new run in another out=DIR")
            self.ema.load_state_dict(state["ema"])
        self.loss_fn.load_state_dict(state["loss"])  # e.g. SigLoss's warm-up counter
        self.optimizer.load_state_dict(state["optimizer"])
        if self.scheduler is not None and state["scheduler"] is not None:
            self.scheduler.load_state_dict(state["scheduler"])
        self.scaler.load_state_dict(state["scaler"])
        self.best.load_state_dict(state["best"])
        self.epoch, self.step = int(state["epoch"]), int(state["step"])
        self.train_time, self.samples_seen = float(state["train_time"]), int(state["samples_seen"])
        self._last_step_s = float(state.get("last_step_s", 0.0))  # the time budget decides as it would have
        self.last_metrics = state.get("last_metrics")
        rng = state["rng"]
        if len(rng) != self.dist.world_size and self.dist.is_main:
            console.print(f"[yellow]warning:[/] checkpoint written by {len(rng)} processes, resuming with "
                          f"{self.dist.world_size}: RNG streams are not continued exactly")
        mine = rng[self.dist.rank] if self.dist.rank < len(rng) else rng[0]
        _set_rng_state(mine)
        self.loader_generator.set_state(mine["loader"])

    # --- logging -----------------------------------------------------------------------------------------
    def _open_logs(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        save_config(self.cfg, self.out / "config.yaml")
        self._csv = CsvLog(self.out / "log.csv", tuple(f"val_{k}" for k in self.metric_keys),
                           resume_step=self.step if self.resumed else None)
        if self.cfg.train.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                console.print("note: tensorboard is not installed (pip install 'rtdepth[log]'); "
                              "logging to log.csv only")
            else:
                self._tb = SummaryWriter(str(self.out / "tb"), purge_step=self.step + 1 if self.resumed else None)

    def _close_logs(self) -> None:
        if self._csv is not None:
            self._csv.close()
            self._csv = None
        if self._tb is not None:
            self._tb.close()
            self._tb = None

    def _lr(self) -> float:
        return float(self.optimizer.param_groups[0]["lr"])

    def _log_step(self, epoch: int, loss: float) -> None:
        lr = self._lr()
        if self._csv is not None:
            self._csv.write({"epoch": epoch, "step": self.step, "phase": "train", "loss": f"{loss:.9g}",
                             "lr": f"{lr:.9g}"})
        if self._tb is not None:
            self._tb.add_scalar("train/loss", loss, self.step)
            self._tb.add_scalar("train/lr", lr, self.step)

    def _end_of_epoch_log(self, mean_loss: float, metrics: dict[str, Any] | None, improved: bool) -> None:
        loss = "" if math.isnan(mean_loss) else f"{mean_loss:.9g}"  # NaN: the validation before training
        row: dict[str, Any] = {"epoch": self.epoch, "step": self.step, "phase": "val" if metrics else "epoch",
                               "loss": loss, "lr": f"{self._lr():.9g}"}
        text = f"epoch {self.epoch}/{self.cfg.train.epochs}  " + (
            "(before training)" if math.isnan(mean_loss) else f"loss {mean_loss:.4f}")
        if metrics is not None:
            for k in self.metric_keys:
                if isinstance(metrics.get(k), (int, float)):
                    row[f"val_{k}"] = f"{float(metrics[k]):.9g}"
                    if self._tb is not None:
                        self._tb.add_scalar(f"val/{k}", float(metrics[k]), self.step)
            shown = [k for k in ("abs_rel", "rmse", "d1", self.best.metric) if k in metrics]
            text += "  " + "  ".join(f"{k} {float(metrics[k]):.4f}" for k in dict.fromkeys(shown))
            text += f"  \\[{metrics.get('protocol', 'none')}]" + ("  [green]best[/]" if improved else "")
        if self._csv is not None:
            self._csv.write(row)
        if self.verbose:
            console.print(text)

    def _summary(self) -> dict[str, Any]:
        return {
            "model": self.cfg.model.name, "epochs": self.epoch, "steps": self.step, "finished": self.finished,
            "protocol": self.cfg.eval.protocol, "align": self.cfg.eval.align,
            "best": {**self.best.state_dict()},
            "final": {"epoch": self.epoch, "metrics": self.last_metrics},
            "train_time_s": self.train_time, "samples_seen": self.samples_seen,
            "samples_per_s": self.samples_seen / self.train_time if self.train_time > 0 else None,
            "world_size": self.dist.world_size, "device": str(self.device),
            "init": self.cfg.model.init, "init_depth": self.init_depth, "init_encoder": self.encoder_transfer,
            "teacher": self.teacher.describe() | {"weight": self.cfg.train.teacher_weight} if self.teacher else None,
        }


def ema_decay(decay: float, averaged: int) -> float:
    """The EMA factor once ``averaged`` weight sets are in the average: ``min(decay, (1 + t) / (10 + t))``, so the
    first updates follow the weights instead of keeping the initialisation (timm's ``ModelEma`` warm-up)."""
    return min(decay, (1.0 + averaged) / (10.0 + averaged))


def build_ema(model: torch.nn.Module, decay: float) -> torch.optim.swa_utils.AveragedModel:
    """An :class:`~torch.optim.swa_utils.AveragedModel` of ``model``'s parameters and buffers with
    ``θ̄ ← β_t θ̄ + (1 − β_t) θ``, ``β_t = ema_decay(decay, t)`` (its first update copies the weights; integer
    buffers such as BatchNorm's step counter take the current value)."""
    from torch.optim.swa_utils import AveragedModel

    def lerp(averaged: list[torch.Tensor], current: list[torch.Tensor], num_averaged: torch.Tensor) -> None:
        if averaged[0].is_floating_point():  # one dtype per call: AveragedModel groups by device and dtype
            torch._foreach_lerp_(averaged, current, 1.0 - ema_decay(decay, int(num_averaged)))
        else:
            torch._foreach_copy_(averaged, current)

    return AveragedModel(model, multi_avg_fn=lerp, use_buffers=True)


def train(cfg: RunConfig, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Build a :class:`Trainer` from ``cfg`` and run it; returns the summary written to ``metrics.json``."""
    return Trainer(cfg, resume=resume, progress=progress).train()
