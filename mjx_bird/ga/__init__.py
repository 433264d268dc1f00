"""Evolutionary wingbeat-parameter search of Sec. 5.3 (Algorithm 5.1), on MJX.

- ``algorithm``: the paper's GA (``PaperGA``, an evosax population-based algorithm) and its pure
  operators; genes <-> joint amplitudes.
- ``evaluate``: fitness of wingbeat parameters over one degree (one vmap over the population) and
  the cosine generator's reference flight.
- ``search``: the per-degree search with counters, checkpoints and exact resume; other evosax
  optimisers by name.
- ``runner``: the ``mjx-bird ga`` subcommand (``add_arguments``, ``main``).
"""

from mjx_bird.ga.algorithm import (
    GENE_SOURCE,
    PaperGA,
    Params,
    State,
    amplitudes_to_genes,
    check_params,
    crossover,
    gene_bounds,
    genes_to_amplitudes,
    mutation,
    rank_selection,
    rank_weights,
    uniform_population,
)
from mjx_bird.ga.evaluate import (
    Evaluation,
    Reference,
    advance,
    cosine_reference,
    evaluate_individual,
    evaluate_population,
    position_error,
)
from mjx_bird.ga.search import (
    OPTIMIZERS,
    Best,
    Counters,
    DegreeResult,
    SearchConfig,
    SearchResult,
    decode,
    generation,
    init_search,
    load_checkpoint,
    make_optimizer,
    optimizer_params,
    run_search,
    save_checkpoint,
    search_degree,
)

__all__ = [
    "GENE_SOURCE",
    "OPTIMIZERS",
    "Best",
    "Counters",
    "DegreeResult",
    "Evaluation",
    "Params",
    "PaperGA",
    "Reference",
    "SearchConfig",
    "SearchResult",
    "State",
    "advance",
    "amplitudes_to_genes",
    "check_params",
    "cosine_reference",
    "crossover",
    "decode",
    "evaluate_individual",
    "evaluate_population",
    "gene_bounds",
    "generation",
    "genes_to_amplitudes",
    "init_search",
    "load_checkpoint",
    "make_optimizer",
    "mutation",
    "optimizer_params",
    "position_error",
    "rank_selection",
    "rank_weights",
    "run_search",
    "save_checkpoint",
    "search_degree",
    "uniform_population",
]
