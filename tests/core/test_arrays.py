"""Arrays as the kernels take them, and the warm-up compiling each kernel once."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from app.core.arrays import kernel_array

ROOT = Path(__file__).resolve().parents[2]


def test_kernel_array_copies_only_what_a_kernel_would_be_compiled_anew_for():
    fresh = np.arange(6, dtype=float)
    assert kernel_array(fresh) is fresh  # already as a kernel takes it: no copy

    frozen = np.arange(6, dtype=float)
    frozen.setflags(write=False)
    out = kernel_array(frozen)
    assert out.flags.writeable and out is not frozen and np.array_equal(out, frozen)

    strided = np.arange(12, dtype=float).reshape(6, 2)[:, 0]
    out = kernel_array(strided)
    assert out.flags.c_contiguous and np.array_equal(out, strided)

    out = kernel_array([1, 2, 3])
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0, 3.0]


_SIGNATURES = """
import json, sys
from numba.core.registry import CPUDispatcher
from app.api.worker import initialize
initialize("ec63m")
seen, many = set(), {}
for name, module in sorted(sys.modules.items()):
    if not name.startswith("app."):
        continue
    for attr, value in vars(module).items():
        if isinstance(value, CPUDispatcher) and id(value) not in seen:
            seen.add(id(value))
            if len(value.signatures) > 1:
                many[f"{value.py_func.__module__}.{value.py_func.__qualname__}"] = [
                    str(s) for s in value.signatures]
print(json.dumps(many))
"""


def test_the_warm_up_calls_every_kernel_with_one_pattern_of_argument_types():
    """Each pattern of argument types is a compile of its own on a fresh machine (a read-only
    configuration compiled ``certify_ends`` and everything under it a second and a third time:
    ~50 s of a 285 s compile). The kernels the service's warm-up reaches from Python are each
    called with one pattern, so that a fresh machine compiles them once. In a process of its
    own: this one's tests call kernels with patterns of their own."""
    run = subprocess.run([sys.executable, "-c", _SIGNATURES], cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    many = json.loads(run.stdout.strip().splitlines()[-1])
    assert many == {}, "kernels called with more than one pattern of argument types:\n" + \
        "\n".join(f"{name}: {len(sigs)} patterns" for name, sigs in many.items())
