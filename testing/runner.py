"""Drawing snapshots for every element and behaviour of an agent and checking each step, with
Hypothesis doing the drawing and the shrinking of a counterexample."""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis.errors import Flaky

from easpec.runtime.invariants import applicable

from .properties import PropertyViolation, check_step
from .stepping import ElementRun

__all__ = ["Outcome", "SETTINGS", "check_run"]

#: what every property run uses: no deadline (the first call of a kinematic model or an image
#: operation is slow), no example database (spec-test runs are reproducible from --seed), and no
#: "explain" phase (Hypothesis's notes on which parts of a counterexample matter: spec-test prints
#: the snapshot itself, and on a 4x4 transform the phase costs far more than the shrinking)
SETTINGS = settings(deadline=None, database=None, report_multiple_bugs=False,
                    phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink],
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.large_base_example, HealthCheck.filter_too_much])


@dataclass
class Outcome:
    run: ElementRun
    examples: int = 0  # steps checked
    seconds: float = 0.0
    fallbacks: dict = field(default_factory=dict)  # spec line -> ?? fallbacks over all examples
    #: spec line -> the examples whose step fell back there at least once
    fell_back_in: dict = field(default_factory=dict)
    #: invariant -> steps of which it was required (its assumption held), of ``examples``
    invariants: dict = field(default_factory=dict)
    #: invariant -> required steps it passed only through a ``??`` default of its own
    defaulted: dict = field(default_factory=dict)
    violation: PropertyViolation | None = None
    #: "source -> target" of each task transition leaving the run's behaviour -> steps its guard held of
    guards: dict = field(default_factory=dict)

    #: an invariant decided on its own terms in fewer than this share of the steps is reported as
    #: nearly vacuous
    VACUOUS = 0.1
    #: a ``??`` that falls back in more than this share of the steps is reported: the drawn
    #: snapshots mostly test its default (the hold path), seldom what it guards
    MOSTLY_DEFAULT = 0.5

    def mostly_default(self) -> list[str]:
        """The spec lines of ``??`` whose default most drawn steps took, in line order."""
        return sorted(k for k, n in self.fell_back_in.items() if self.examples and n > self.MOSTLY_DEFAULT * self.examples)

    def decided(self, name: str) -> int:
        """The steps of which invariant ``name`` was required and decided without a ``??`` default."""
        return self.invariants[name] - self.defaulted.get(name, 0)

    def vacuous(self) -> list[str]:
        """The invariants whose assumption held, or that were decided without a default, too rarely
        for the check to say much."""
        return [k for k in self.invariants if self.examples and self.decided(k) < self.VACUOUS * self.examples]

    @property
    def passed(self) -> bool:
        return self.violation is None

    @property
    def target(self) -> str:
        """"cpp" when the run's C++ twin was checked too (and compared with the Python step), else "python"."""
        return "python" if self.run.cpp is None else "cpp"


def check_run(run: ElementRun, examples: int = 200, seed: int = 0, memory: str = "around") -> Outcome:
    """Check ``examples`` drawn snapshots of ``run`` (and of its C++ twin, ``run.cpp``, when it has
    one); a violation is shrunk to a small counterexample."""
    outcome = Outcome(run)
    outcome.invariants = {i.name: 0 for i in applicable(run.definition, run.behaviour)}
    outcome.guards = {f"{t.source} -> {t.target}": 0 for t in run.transitions()}

    @hypothesis_seed(seed)
    @settings(SETTINGS, max_examples=examples)
    @given(run.snapshots(memory))
    def prop(snapshot):
        result = check_step(run, snapshot)
        outcome.examples += 1
        for site, n in result.fallbacks.items():
            outcome.fallbacks[site] = outcome.fallbacks.get(site, 0) + n
            outcome.fell_back_in[site] = outcome.fell_back_in.get(site, 0) + (n > 0)
        for name, held in result.guards.items():
            outcome.guards[name] += held
        for name, required in result.required.items():
            outcome.invariants[name] += required
            outcome.defaulted[name] = outcome.defaulted.get(name, 0) + result.defaulted.get(name, False)

    start = time.perf_counter()
    try:
        with warnings.catch_warnings():  # numerical warnings of drawn values are not findings
            warnings.simplefilter("ignore", RuntimeWarning)
            prop()
    except PropertyViolation as exc:  # Hypothesis re-raises the shrunk example's violation last
        outcome.violation = exc
    except Flaky as exc:
        raise RuntimeError(f"{run.label}: a step is not reproducible: {exc}") from exc
    outcome.seconds = time.perf_counter() - start
    return outcome
