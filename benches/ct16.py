#!/usr/bin/env python3
"""A 16-bit test volume for docs/BENCHMARKS.md, *Store size*: the MNI
template scaled to 16 bits (×16) with Gaussian noise of σ = 12, as u16 raw
(x fastest, 197×233×189), standing in for a CT or MRI scan stored with 16
bits a sample.

Usage: python3 benches/ct16.py OUT.raw   (needs numpy)
"""
import sys

import numpy as np

from peers import mni

volume = mni() * 16 + np.random.default_rng(1).normal(0.0, 12.0, (189, 233, 197))
np.clip(volume, 0, 65535).astype("<u2").tofile(sys.argv[1])
