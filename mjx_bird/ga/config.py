"""Static settings of the per-degree search (``SearchConfig``) and the optimisers' names.

``SearchConfig()`` is the search that traces a flight; ``SearchConfig.literal(P, G)`` is
Algorithm 5.1 as printed. Optimisers: ``paper_ga`` (``algorithm.PaperGA``), the short aliases
kept for the command line, or any algorithm of evosax's registry by name
(``evosax.algorithms.algorithms``), in any letter case.
"""

from __future__ import annotations

import dataclasses

from evosax.algorithms import algorithms as EVOSAX_ALGORITHMS

from mjx_bird.ga.algorithm import GENE_LAYOUTS, STEP_ADAPTATIONS, n_genes
from mjx_bird.ga.evaluate import SCORES
from mjx_bird.ga.polish import POLISH_MODES
from mjx_bird.runtime import parallel

#: Short names kept for evosax's algorithms that the command line has always offered.
ALIASES = {"simple_ga": "SimpleGA", "cma_es": "CMA_ES", "de": "DifferentialEvolution"}
#: Optimisers selectable by name: ``paper_ga``, the aliases, and every evosax registry name.
OPTIMIZERS = ("paper_ga", *ALIASES, *EVOSAX_ALGORITHMS)
_MIN_POPULATION = {"DifferentialEvolution": 4, "SV_CMA_ES": 4, "SV_Open_ES": 4}
SV_POPULATIONS = 2  # Stein-variational ESs: the population is split into this many particles
#: How many gene sets an individual carries (``SearchConfig.plan``): one for the whole horizon,
#: or two, this wingbeat's and the next one's.
PLANS = ("one", "two")


def canonical_optimizer(name: str) -> str:
    """``paper_ga`` or the evosax registry key of ``name`` (aliases and any letter case)."""
    if name == "paper_ga":
        return name
    if name in ALIASES:
        return ALIASES[name]
    for key in EVOSAX_ALGORITHMS:
        if key.lower() == str(name).lower():
            return key
    raise ValueError(
        f"optimizer must be paper_ga, one of {', '.join(ALIASES)}, or an evosax algorithm "
        f"({', '.join(EVOSAX_ALGORITHMS)}); got {name!r}"
    )


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Static settings of the search (sizes and switches; hashable, a jit static argument).

    The defaults are the search that traces a flight (measured in experiments/ga_vs_cosine.py);
    ``literal`` gives Algorithm 5.1 as printed.

    - population_size P, generations G per degree (at most, see ``tolerance``);
    - optimizer: a name of ``OPTIMIZERS``;
    - elitism: best individuals kept unchanged (``paper_ga`` only; 0 in the paper);
    - horizon_degrees H: degrees each individual is flown and scored over (1 = Algorithm 5.1).
      The default, half a wingbeat, held cruise and turn of the combined flight within 0.052 m
      over 3 wingbeats for seeds 0 and 1; at 90 degrees the search lost one of the four (the
      vehicle's slow speed and height mode does not show in a quarter wingbeat; README);
    - score: ``sum``, the mean error over the horizon's degrees, or ``end``, the error after it;
    - step: ``paper_ga``'s mutation step, ``fixed`` (the paper's) or ``self_adaptive``;
    - genes: ``mirrored`` (the paper's 18) or ``asymmetric`` (30, each wing its own). The
      default is ``asymmetric``: from a recorded state with the small asymmetry every real
      flight has, mirrored wings cannot hold the heading (this vehicle has almost no
      weathercock stability and the tail twist is weak), and the search drifts sideways within
      two wingbeats (measured in README's GA section);
    - wingbeat_horizon: score the horizon only to the end of the current wingbeat (at least
      ``min_horizon_degrees``), since a wingbeat's genes are its own and the reference may
      change its stroke at the boundary (the cosine generator's Delta is set per wingbeat).
      Off by default: measured worse, the short horizons at the end of each wingbeat cannot see
      the velocity they leave, and the error grew to 0.1-0.14 m after each boundary (README);
    - wingbeat_generations: generations at the first degree of the search and of every
      wingbeat (0, the default: G), where the self-adaptive steps are also set back to
      ``mutation_scale``: the population carried from the last wingbeat has closed in on that
      stroke's genes, and the reference may fly another stroke from there;
    - plan: ``one`` gene set per individual, held over the whole horizon (the default), or
      ``two``: this wingbeat's set and the next one's, for horizons that cross a wingbeat
      boundary. The individual flies its first set to the boundary and its second after it;
      the committed degree flies the first set only. While the horizon ends inside the wingbeat
      the second set is tied to the first (a copy at the start of each degree: it cannot change
      the fitness); once the horizon crosses, both evolve; at the boundary every individual's
      second set becomes its first (``plan_population``). Population-based optimisers only;
      not with ``wingbeat_horizon``. Over 10 wingbeats it held 0.10 m at every degree in three
      of four runs (cruise and turn, seeds 0 and 1; 0.063-0.082 m), where one set passed 0.10
      m in the second or third wingbeat of cruise, but lost seed 0's cruise in its ninth
      wingbeat (docs/results/ga); one set stays the default, with which every other page was
      measured;
    - terminal: weight of the velocity the horizon ends with (``evaluate.terminal_error``: the
      last degree's displacement against the desired one's, times H, as a position error) in
      the fitness; 0, the default: positions only. Meant for the slow drift in speed and height
      that half a wingbeat of positions hardly shows; at 1, with a plan of two, measured worse
      than without (docs/results/ga);
    - polish: K gradient steps (Adam, ``polish_rate`` rad) on each degree's best genes after
      its generations, the gradient of their fitness taken through the horizon's rollout
      (``polish.polish``, a memetic GA); the degree commits the best of the unpolished and
      polished genes. 0, the default: none. ``polish_mode``: ``lamarckian`` writes the polished
      genes back into the population (population-based optimisers), ``baldwinian`` only scores
      and commits them;
    - reevaluate: re-score the carried population at the start of every degree;
    - tolerance (m): stop a degree's generations once the best individual's RMS 3D error over the
      horizon is below it (0, the default: always run G). ``generations=20, tolerance=0.01``
      runs as many of up to 20 generations as a degree needs (about one where the flight is
      easy, all 20 where the reference turns): at H = 90 it held the turn of the combined flight within
      0.027 m where G = 5 lost it by 0.17 m, but drifted 0.24 m in cruise where G = 5 held
      0.021 m (README);
    - min_generations: with ``tolerance``, generations every degree runs before the tolerance
      may stop it (0, the default);
    - shard: split each generation's population across the CPU devices (``parallel``; the same
      search to float32 rounding: XLA compiles each device's smaller batch differently; used
      only with several devices and a P that splits evenly). A literal generation is one
      physics step per individual, too little to pay for the devices' synchronisation
      (measured P = 100, G = 20, H = 1: 124-126k evaluations/s on one device, 68-72k on two);
      at H = 180 it pays (P = 32, G = 5: 519-672 on one device, 792-1,073 on two;
      docs/results/ga).
    """

    population_size: int = 32
    generations: int = 5
    optimizer: str = "paper_ga"
    elitism: int = 1
    horizon_degrees: int = 180
    score: str = "sum"
    step: str = "self_adaptive"
    genes: str = "asymmetric"
    wingbeat_horizon: bool = False
    plan: str = "one"
    terminal: float = 0.0
    polish: int = 0
    polish_mode: str = "lamarckian"
    polish_rate: float = 0.01
    min_horizon_degrees: int = 10
    wingbeat_generations: int = 0
    reevaluate: bool = True
    tolerance: float = 0.0
    min_generations: int = 0
    shard: bool = False

    @classmethod
    def literal(cls, population_size: int = 100, generations: int = 1000, **kw) -> "SearchConfig":
        """Algorithm 5.1 as printed: the 18 mirrored genes, horizon 1, the fixed mutation step, no
        elite, no re-evaluation (the paper's scale by default)."""
        settings = dict(
            horizon_degrees=1,
            score="end",
            step="fixed",
            elitism=0,
            reevaluate=False,
            genes="mirrored",
            wingbeat_horizon=False,
            plan="one",
            terminal=0.0,
            polish=0,
            wingbeat_generations=0,
            tolerance=0.0,
            min_generations=0,
        )
        return cls(population_size, generations, **{**settings, **kw})

    @property
    def n_genes(self) -> int:
        """Genes of one set: what a committed degree flies."""
        return n_genes(self.genes)

    @property
    def plan_sets(self) -> int:
        return PLANS.index(self.plan) + 1 if self.plan in PLANS else 1

    @property
    def genome_size(self) -> int:
        """Genes the optimiser searches: ``n_genes`` per set of the plan."""
        return self.n_genes * self.plan_sets

    @property
    def algorithm(self) -> str:
        return canonical_optimizer(self.optimizer)

    def split(self) -> bool:
        """True if the population is split across devices (``shard`` and it splits evenly)."""
        return self.shard and parallel.can_shard(self.population_size)

    def validate(self) -> None:
        """Raise ValueError naming the allowed range of the first bad setting."""
        algo = self.algorithm
        p_min = _MIN_POPULATION.get(algo, 2)
        if int(self.population_size) != self.population_size or self.population_size < p_min:
            raise ValueError(
                f"population size must be an integer >= {p_min} for {self.optimizer}, "
                f"got {self.population_size}"
            )
        if algo.startswith("SV_") and self.population_size % SV_POPULATIONS:
            raise ValueError(f"population size must be even for {algo}")
        if int(self.generations) != self.generations or self.generations < 1:
            raise ValueError(f"generations must be an integer >= 1, got {self.generations}")
        if not 0 <= self.elitism < self.population_size:
            raise ValueError(
                f"elitism must be in [0, population size - 1 = {self.population_size - 1}], "
                f"got {self.elitism}"
            )
        if (
            int(self.horizon_degrees) != self.horizon_degrees
            or not 1 <= self.horizon_degrees <= 360
        ):
            raise ValueError(
                f"horizon_degrees must be an integer in [1, 360], got {self.horizon_degrees}"
            )
        for name, value, allowed in (
            ("score", self.score, SCORES),
            ("step", self.step, STEP_ADAPTATIONS),
            ("genes", self.genes, GENE_LAYOUTS),
            ("plan", self.plan, PLANS),
            ("polish_mode", self.polish_mode, POLISH_MODES),
        ):
            if value not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
        if int(self.min_horizon_degrees) != self.min_horizon_degrees or not (
            1 <= self.min_horizon_degrees <= 360
        ):
            raise ValueError(
                f"min_horizon_degrees must be an integer in [1, 360], got {self.min_horizon_degrees}"
            )
        if int(self.wingbeat_generations) != self.wingbeat_generations or not (
            0 <= self.wingbeat_generations <= 100_000
        ):
            raise ValueError(
                f"wingbeat_generations must be an integer in [0, 100000], got "
                f"{self.wingbeat_generations}"
            )
        if int(self.min_generations) != self.min_generations or not (
            0 <= self.min_generations <= self.generations
        ):
            raise ValueError(
                f"min_generations must be an integer in [0, generations = {self.generations}], "
                f"got {self.min_generations}"
            )
        if not (0.0 <= float(self.tolerance) < 10.0):
            raise ValueError(f"tolerance must be in [0, 10) m, got {self.tolerance}")
        if not (0.0 <= float(self.terminal) <= 100.0):
            raise ValueError(f"terminal must be in [0, 100], got {self.terminal}")
        if int(self.polish) != self.polish or not 0 <= self.polish <= 1000:
            raise ValueError(f"polish must be an integer in [0, 1000], got {self.polish}")
        if not (0.0 < float(self.polish_rate) <= 1.0):
            raise ValueError(f"polish_rate must be in (0, 1] rad, got {self.polish_rate}")
        if self.plan == "two" and self.wingbeat_horizon:
            raise ValueError("plan two plans past the wingbeat boundary: not with wingbeat_horizon")
