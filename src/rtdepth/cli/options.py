"""Options that several commands share, defined once (the same flag means the same thing everywhere)."""

from __future__ import annotations

import typer

#: ``--backend`` of the commands that run a depth model over files (predict, eval)
BACKEND = typer.Option(None, "--backend", help="auto | torch | onnxruntime | openvino (auto: the fastest "
                                               "installed within 1 % of fp32, named)")
#: ``--precision`` beside :data:`BACKEND`
PRECISION = typer.Option(None, "--precision", help="fp32 | bf16 | fp16 | int8 (with --backend)")
#: ``--tta``: :func:`rtdepth.models.predict.check_tta`'s choices
TTA = typer.Option("none", "--tta", help="test-time augmentation: none | flip (the mean of the prediction and "
                                         "the mirrored prediction of the mirrored image; 2 passes)")
#: the camera options beside a command's own ``--fx`` (predict, adapt)
FY = typer.Option(None, "--fy", help="focal length y (default fx)")
CX = typer.Option(None, "--cx", help="principal point x (default image centre)")
CY = typer.Option(None, "--cy", help="principal point y (default image centre)")
