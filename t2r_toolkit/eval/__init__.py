"""Evaluation as the paper does it: contact P/R/F1/FPR and onset error, object-motion error, task completion.

- `metrics`: the contact metrics on (T, K) timelines, pooled over demonstrations;
- `evaluate`: retarget a demonstration with any registered retargeter, reconstruct, score (`t2r eval`);
- `plots`: contact timelines.
"""
