"""Evolutionary wingbeat-parameter search of Sec. 5.3 (Algorithm 5.1), on MJX.

- ``algorithm``: the paper's GA (``PaperGA``, an evosax population-based algorithm) and its pure
  operators, the fixed or self-adaptive mutation step; genes <-> joint amplitudes (the paper's
  18 mirrored genes or 30 asymmetric ones).
- ``evaluate``: fitness of wingbeat parameters over a horizon of degrees (one vmap over the
  population), the recorded commit of the chosen degree, and the cosine generator's flight.
- ``reference``: a recorded cosine flight as the search's start state and desired positions.
- ``config``: the search's static settings (``SearchConfig``; ``literal`` is Algorithm 5.1) and
  the optimisers' names (``paper_ga`` and every evosax algorithm);
- ``optimizers``: the optimisers by name, their parameters, the unit box -> genes mapping;
- ``degree``: one degree, jitted: the initialisation, a generation, the degree's generations and
  its committed rollout, the best so far and the counters, a two-set plan's boundary shift;
- ``polish``: the memetic step, gradient steps (optax) on a degree's best genes through the
  horizon's rollout, written back into the population or only scored;
- ``search``: the per-degree search over the degrees, its checkpoints and exact resume;
- ``result``: what a search produced (``SearchResult``) and the committed flight's records;
- ``checkpoint``: the search's atomic checkpoints and their fingerprint.

Floor 2 of the house (controllers and optimisers): imports the physics core only; may be
imported by the runs-and-reports floor (``mjx_bird.runs.ga_runs``: files, summaries, the comparison)
and the command line (``mjx_bird.cli.ga``).
"""

from mjx_bird.ga.algorithm import (
    GENE_LAYOUTS,
    GENE_SOURCE,
    STEP_ADAPTATIONS,
    PaperGA,
    Params,
    State,
    adapt_step,
    amplitudes_to_genes,
    check_params,
    crossover,
    gene_bounds,
    genes_to_amplitudes,
    mutation,
    n_genes,
    rank_selection,
    rank_weights,
    uniform_population,
)
from mjx_bird.ga.checkpoint import load_checkpoint, save_checkpoint
from mjx_bird.ga.config import OPTIMIZERS, PLANS, SearchConfig, canonical_optimizer
from mjx_bird.ga.degree import (
    Best,
    Counters,
    DegreeResult,
    generation,
    init_search,
    plan_population,
    search_degree,
)
from mjx_bird.ga.evaluate import (
    SCORES,
    Evaluation,
    Reference,
    advance,
    commit,
    cosine_reference,
    evaluate_individual,
    evaluate_population,
    horizon_weights,
    position_error,
)
from mjx_bird.ga.optimizers import decode, make_optimizer, optimizer_params
from mjx_bird.ga.polish import POLISH_MODES
from mjx_bird.ga.reference import RecordReference, from_record
from mjx_bird.ga.result import RECORD_FIELDS, SearchResult
from mjx_bird.ga.search import run_search

__all__ = [
    "GENE_LAYOUTS",
    "GENE_SOURCE",
    "OPTIMIZERS",
    "PLANS",
    "POLISH_MODES",
    "RECORD_FIELDS",
    "SCORES",
    "STEP_ADAPTATIONS",
    "Best",
    "Counters",
    "DegreeResult",
    "Evaluation",
    "Params",
    "PaperGA",
    "RecordReference",
    "Reference",
    "SearchConfig",
    "SearchResult",
    "State",
    "adapt_step",
    "advance",
    "amplitudes_to_genes",
    "canonical_optimizer",
    "check_params",
    "commit",
    "cosine_reference",
    "crossover",
    "decode",
    "evaluate_individual",
    "evaluate_population",
    "from_record",
    "gene_bounds",
    "generation",
    "genes_to_amplitudes",
    "horizon_weights",
    "init_search",
    "plan_population",
    "load_checkpoint",
    "make_optimizer",
    "mutation",
    "n_genes",
    "optimizer_params",
    "position_error",
    "rank_selection",
    "rank_weights",
    "run_search",
    "save_checkpoint",
    "search_degree",
    "uniform_population",
]
