"""Keeping freed memory: the same large temporaries stop page-faulting back in."""

from __future__ import annotations

import json
import platform
import subprocess
import sys

import pytest

PROBE = r"""
import json, resource, sys
import numpy as np
from ser import heap
kept = heap.retain_freed_memory() if sys.argv[1] == "keep" else False
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
def one_file():  # like extraction: several 1 MiB temporaries alive at once, then freed
    return sum(float(a[0]) for a in [np.ones(2**20 // 8) for _ in range(8)])
one_file()  # the first file maps its pages under either policy
before = faults()
for _ in range(10):
    one_file()
print(json.dumps({"kept": kept, "again": heap.retain_freed_memory() == kept,
                  "faults": faults() - before}))
"""


def probe(policy: str) -> dict:
    r = subprocess.run([sys.executable, "-c", PROBE, policy], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                    reason="the thresholds are glibc's")
def test_freed_memory_is_reused_instead_of_faulted_back_in():
    default, kept = probe("default"), probe("keep")
    assert kept["kept"] is True and kept["again"]
    pages = 10 * 8 * 2**20 // 4096
    assert default["faults"] > 0.5 * pages  # glibc trims the heap after each file
    assert kept["faults"] < 0.05 * pages  # the heap keeps it for the next one

