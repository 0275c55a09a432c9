"""Largest stable fixed communication step near the bound, against h_stable
(docs/design.md, "Sampled-data stability near the bound (h_stable)").

Run: python benchmarks/stability_study.py    (about two minutes)
"""

import time

from pmlm_model.analysis.stability import study_markdown

if __name__ == "__main__":
    t0 = time.perf_counter()
    print(study_markdown())
    print(f"wall time {time.perf_counter() - t0:.1f} s")
