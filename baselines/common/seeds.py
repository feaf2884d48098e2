"""Episode seed bands: which seeds train, check, demonstrate and score, declared once.

Every episode is seeded on its own (``env.reset(seed=s)``); a band is the first seed of a
run of consecutive seeds (``seed, seed + 1, ...``), so figures on different bands come from
different episodes.

* ``0, 1, ...``: training environments (``--seed`` plus the copy index) and the default
  ``cobot evaluate --seed``.
* :data:`TRAINING_CHECK_SEED` (10 000+): the final check of every ``cobot train`` run,
  written into the manifest as ``success_rate``; seen by the run's checkpoint selection,
  so not a held-out figure.
* :data:`HELDOUT_SEED` (20 000+): the first held-out set, never used in training or its
  check (``cobot analyse heldout``, the diagnoses, the ``--seed`` of held-out
  ``cobot evaluate`` runs in the docs).
* :data:`SECOND_HELDOUT_SEED` (30 000+): a second, independent held-out set, scored where a
  choice (a checkpoint, a run) was made on the first.
* :data:`DEMONSTRATION_SEED` (50 000+): the scripted demonstrations and DAgger rounds of
  imitation learning; a run with ``--seed k`` starts its own
  :data:`DEMONSTRATION_STRIDE` seeds further per ``k``.
* :data:`OBSERVATION_STATISTICS_SEED` (60 000+): the random-action episodes whose
  observations set a BenchMARL run's frozen normaliser (``--marl obs_norm=true``), the
  same :data:`DEMONSTRATION_STRIDE` further per ``--seed k``.
"""

from __future__ import annotations

#: First seed of the final check of a training run (greedy policy, the manifest's success).
TRAINING_CHECK_SEED = 10_000

#: First seed of the first held-out set.
HELDOUT_SEED = 20_000

#: First seed of the second held-out set.
SECOND_HELDOUT_SEED = 30_000

#: First seed of the imitation demonstrations (and the DAgger rounds after them).
DEMONSTRATION_SEED = 50_000

#: Demonstration seeds of one ``--seed`` of a phase-experts run: ``--seed k`` starts at
#: ``DEMONSTRATION_SEED + k * DEMONSTRATION_STRIDE``.
DEMONSTRATION_STRIDE = 1000

#: First seed of the random-action episodes that set a BenchMARL run's observation normaliser.
OBSERVATION_STATISTICS_SEED = 60_000
