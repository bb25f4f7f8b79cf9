"""The paper's figures (§IV) that the optimiser's results are printed beside."""

from __future__ import annotations

#: The paper's optimum (§IV) and pulley ratio, printed beside our results.
PAPER_LENGTHS_MM: dict[str, float] = {"knuckle_length_mm": 34.2, "proximal_length_mm": 58.4,
                                      "distal_length_mm": 44.4}
PAPER_PULLEY_RATIO = 1.35
PAPER_POOL_SIZE = 760
PAPER_ITERATIONS = 200
