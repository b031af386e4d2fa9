"""An optional vision-language assessor over any OpenAI-compatible chat API (MAV-SLAM's Co-Instruct slot).

The frame is sent as a PNG data URL with a prompt that asks for one JSON object
``{"primary": LABEL, "severity": 0..5, "score": 0..1, "probs": {LABEL: p}}``; the answer is validated
(:func:`parse_answer`). A timeout, an HTTP or connection error, or an answer that is not valid JSON of that
shape falls back to the built-in assessor; the reason is logged (logger ``rtdepth.perception.vlm``) and
kept in ``report.details["vlm_error"]``.

Configuration, from the environment unless given: ``RTDEPTH_VLM_BASE_URL`` (e.g.
``http://127.0.0.1:8000/v1``), ``RTDEPTH_VLM_MODEL``, ``RTDEPTH_VLM_API_KEY`` (else ``OPENAI_API_KEY``,
else a placeholder: local servers ignore it), ``RTDEPTH_VLM_TIMEOUT`` in seconds (default 10).

A **circuit breaker** keeps a hanging server from costing the timeout on every frame: after a timeout or a
connection error the server is not asked for the next ``retry_after`` frames (``RTDEPTH_VLM_RETRY_AFTER``,
default 30), which the built-in assessor answers at once (said once in the log; each report's
``details["vlm_error"]`` says the frame was skipped and why); then one frame tries the server again.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import re
import time
from typing import Any, Callable

import cv2
import numpy as np

from .degradations import to_uint8
from .registry import CLEAN, labels
from .report import QualityReport, one_hot

log = logging.getLogger("rtdepth.perception.vlm")

def prompt() -> str:
    """The VLM's instruction, naming every registered label."""
    return ("You are an image-quality assessor for a robot's camera. Look at the image and name its main "
            "degradation, one of: " + ", ".join(labels()) + " ('clean' if none). Rate its severity from 1 (slight) "
            "to 5 (extreme), 0 for clean, and a quality score from 0 (unusable) to 1 (perfect). Answer with ONE "
            'JSON object only, no prose: {"primary": "<label>", "severity": <int>, "score": <float>, '
            '"probs": {"<label>": <float>, ...}}')


class VLMConfigError(ValueError):
    """The VLM assessor is not configured (no base URL or model)."""


class VLMAnswerError(ValueError):
    """The model's answer is not the JSON object asked for."""


def image_data_url(image: np.ndarray) -> str:
    """A ``data:image/png;base64,...`` URL of a float RGB image in [0,1]."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(to_uint8(image), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover
        raise RuntimeError("PNG encoding failed")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def _extract_json(text: str) -> Any:
    text = text.strip()
    fence = re.search(r"```(?:json)?\s*(.*?)```", text, re.S)
    if fence:
        text = fence.group(1).strip()
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise VLMAnswerError(f"answer is not JSON ({err.msg} at char {err.pos}): {text[:80]!r}") from None


def parse_answer(text: str | None, source: str) -> QualityReport:
    """Validate the model's answer into a report; every violation raises :class:`VLMAnswerError`."""
    if not text:
        raise VLMAnswerError("empty answer")
    obj = _extract_json(text)
    if not isinstance(obj, dict):
        raise VLMAnswerError(f"answer must be a JSON object, got {type(obj).__name__}")
    primary = obj.get("primary")
    if primary not in labels():
        raise VLMAnswerError(f"'primary' must be one of {list(labels())}, got {primary!r}")
    sev = obj.get("severity")
    if isinstance(sev, bool) or not isinstance(sev, (int, float)) or float(sev) != int(sev):
        raise VLMAnswerError(f"'severity' must be an integer 0..5, got {sev!r}")
    sev = int(sev)
    if primary == CLEAN:
        sev = 0
    elif not 1 <= sev <= 5:
        raise VLMAnswerError(f"'severity' of {primary!r} must be 1..5, got {sev}")
    probs = obj.get("probs")
    if probs is None:
        probs = one_hot(primary)
    else:
        if not isinstance(probs, dict) or not all(k in labels() for k in probs):
            raise VLMAnswerError(f"'probs' must map labels {list(labels())} to numbers, got {probs!r}")
        vals = {k: probs.get(k, 0.0) for k in labels()}
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 for v in vals.values()):
            raise VLMAnswerError(f"'probs' values must be non-negative numbers, got {probs!r}")
        total = float(sum(vals.values()))
        if total <= 0:
            raise VLMAnswerError("'probs' sum to 0")
        probs = {k: float(v) / total for k, v in vals.items()}
    score = obj.get("score", 1.0 - sev / 5.0)
    if isinstance(score, bool) or not isinstance(score, (int, float)) or not 0.0 <= float(score) <= 1.0:
        raise VLMAnswerError(f"'score' must be a number in [0,1], got {score!r}")
    return QualityReport(score=float(score), probs=probs, primary=primary, severity=sev, source=source)


class VLMAssessor:
    """Assess through an OpenAI-compatible chat endpoint, falling back to ``fallback`` on any failure."""

    def __init__(self, base_url: str | None = None, model: str | None = None, api_key: str | None = None,
                 timeout: float | None = None, fallback: Callable[[np.ndarray], QualityReport] | None = None,
                 retry_after: int | None = None) -> None:
        from openai import OpenAI

        self.base_url = base_url or os.environ.get("RTDEPTH_VLM_BASE_URL")
        self.model = model or os.environ.get("RTDEPTH_VLM_MODEL")
        if not self.base_url or not self.model:
            raise VLMConfigError("the VLM assessor needs a base URL and a model: set RTDEPTH_VLM_BASE_URL and "
                                 "RTDEPTH_VLM_MODEL (or pass base_url=, model=)")
        key = api_key or os.environ.get("RTDEPTH_VLM_API_KEY") or os.environ.get("OPENAI_API_KEY") or "not-needed"
        self.timeout = float(timeout if timeout is not None else os.environ.get("RTDEPTH_VLM_TIMEOUT", 10.0))
        self.client = OpenAI(base_url=self.base_url, api_key=key, timeout=self.timeout, max_retries=0)
        self._fallback = fallback
        self.name = f"vlm/{self.model}"
        self.failures = 0
        self.retry_after = int(retry_after if retry_after is not None
                               else os.environ.get("RTDEPTH_VLM_RETRY_AFTER", 30))
        if self.retry_after < 0:
            raise VLMConfigError(f"retry_after must be >= 0 frames, got {self.retry_after}")
        self.skipped = 0  # frames answered by the fallback while the circuit was open
        self._skip_left = 0
        self._open_reason: str | None = None

    @property
    def fallback(self) -> Callable[[np.ndarray], QualityReport]:
        if self._fallback is None:  # the shipped learned assessor (not through assessment: it imports this module)
            from .learned import LearnedAssessor

            self._fallback = LearnedAssessor()
        return self._fallback

    def ask(self, image: np.ndarray) -> str | None:
        """One chat completion; returns the answer's text."""
        resp = self.client.chat.completions.create(
            model=self.model, temperature=0,
            messages=[{"role": "user", "content": [
                {"type": "text", "text": prompt()},
                {"type": "image_url", "image_url": {"url": image_data_url(image)}}]}])
        return resp.choices[0].message.content if resp.choices else None

    def __call__(self, image: np.ndarray) -> QualityReport:
        import openai

        t0 = time.perf_counter()
        if self._skip_left > 0:  # the circuit is open: do not wait for a server that just hung
            self._skip_left -= 1
            self.skipped += 1
            reason = f"skipped: the server failed ({self._open_reason}); retrying after {self._skip_left} frame(s)"
        else:
            try:
                report = parse_answer(self.ask(image), self.name)
                report.ms = (time.perf_counter() - t0) * 1e3
                self._open_reason = None
                return report
            except (openai.APIError, VLMAnswerError) as err:  # APIError: timeouts, connection and HTTP errors
                reason = f"{type(err).__name__}: {err}"
                if isinstance(err, openai.APIConnectionError) and self.retry_after:  # timeouts included
                    if self._open_reason is None:
                        log.warning("VLM assessor %s did not answer (%s): not asked for the next %d frames, "
                                    "the built-in assessor answers them", self.name, reason, self.retry_after)
                    self._open_reason, self._skip_left = reason, self.retry_after
                    reason += f"; not asked for the next {self.retry_after} frame(s)"
            self.failures += 1
            if self._skip_left == 0:
                log.warning("VLM assessor %s failed (%s); using the built-in assessor", self.name, reason)
        report = self.fallback(image)
        report.details = {**report.details, "vlm_error": reason}
        report.ms = (time.perf_counter() - t0) * 1e3
        return report
