"""spinetwin on Ray: cohort evaluation, dataset generation and tuning past one machine.

The ``spinetwin`` binary does every scan, every frame and every objective; this package
only spreads its commands over a Ray cluster (one task per patient), caches what each
task produced so that a re-run skips finished work, and gathers the results with the
binary's own aggregation. Everything it produces is simulated (generated patients,
synthetic ultrasound images, emulated devices).
"""

__all__ = ["binary", "cache", "dataset", "evaluate", "search"]
