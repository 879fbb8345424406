"""The torch device a user asked for, checked before anything is built on it."""

from __future__ import annotations

import torch

from cvmpc_ros.errors import InputError


def check_device(name: str | torch.device) -> torch.device:
    """``name`` as a torch device that this machine has.

    Raises:
        InputError: an unknown device string, or a CUDA device where torch has no CUDA (a CPU build,
            no GPU, or an index beyond the GPUs there are) — one line naming the device.
    """
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise InputError(f"device '{name}': not a torch device ({exc})") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            why = "this torch build has no CUDA" if torch.version.cuda is None else "no CUDA GPU is visible"
            raise InputError(f"device '{name}': CUDA is not available here ({why}); use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InputError(f"device '{name}': only {torch.cuda.device_count()} CUDA device(s) here")
    elif dev.type not in ("cpu", "cuda"):
        raise InputError(f"device '{name}': only cpu and cuda are supported")
    return dev
