r"""A covariance-adapted Alliance Algorithm: tribes drawn from a learnt normal distribution, allied by the paper's rule.

:class:`CMAAllianceAlgorithm` (``method="alliance-cma"``) keeps the paper's iteration (:mod:`alliance.optim.alliance`:
tribes, the token, the join rule :math:`s(J) > s(a) \wedge s(J) > s(b) \wedge r(J) \le L`, an alliance's point the
mean of its tribes) and replaces only how an iteration's tribes are generated, the freedom the paper leaves
("similar to the winning alliance of the last"). Variables are normalized, :math:`\xi = (x - \ell)/(u - \ell) \in
[0, 1]^d`; iteration :math:`k` draws its :math:`N` tribes

.. math:: \xi_i = \Pi\bigl(m_k + \sigma_k B_k D_k z_i\bigr), \qquad z_i \sim \mathcal N(0, I),

where :math:`C_k = B_k D_k^2 B_k^\top` is the learnt covariance, :math:`\sigma_k` the step size and :math:`\Pi`
the clip onto :math:`[0, 1]^d`; with ``elitist`` the best point since the last restart is tribe 0. The update after
each iteration is CMA-ES's (N. Hansen, *The CMA Evolution Strategy: A Tutorial*, arXiv:1604.00772, eqs. 39–47,
with the tutorial's default constants; the same equations as pycma's ``CMAEvolutionStrategy.tell``, which
:mod:`tests.optim.test_alliance_cma` checks number for number, with and without its active update), applied to
what the iteration evaluated. Every evaluated member set, tribe or alliance, is ranked by
:func:`~alliance.optim.problem.rank_key` (within every limit first, by objective; then by total relative excess)
and the :math:`\mu = \lfloor N/2 \rfloor` best, :math:`\xi_{1:\mu}`, with weights
:math:`w_i \propto \ln\frac{N+1}{2} - \ln i` and :math:`\mu_\text{eff} = 1/\sum w_i^2`, give the steps
:math:`y_i = (\xi_{i} - m_k)/\sigma_k`. An alliance's point is not a draw of the distribution (a mean of :math:`a`
tribes has :math:`1/a` of its variance), nor is a clipped tribe, so each step is *repaired* as pycma repairs
injected solutions: shortened, if needed, to the Mahalanobis length
:math:`\lVert C_k^{-1/2} y_i \rVert \le \sqrt d + 2d/(d+2)`. Then

.. math::

    m_{k+1} &= m_k + \sigma_k \textstyle\sum_i w_i y_i \quad(\texttt{mean="recombination"};\;
        \texttt{"winner"}: m_{k+1} = \xi^*, \text{ the best point since the restart, with } \mu_\text{eff} = 1
        \text{ in the paths}) \\
    p_\sigma &\leftarrow (1 - c_\sigma) p_\sigma + \sqrt{c_\sigma (2 - c_\sigma) \mu_\text{eff}}\;
        C_k^{-1/2} \frac{m_{k+1} - m_k}{\sigma_k} \\
    h_\sigma &= \mathbb 1\Bigl[\lVert p_\sigma \rVert / \sqrt{1 - (1 - c_\sigma)^{2(g+1)}}
        < (1.4 + \tfrac{2}{d+1})\, \chi_d\Bigr], \qquad
        \chi_d = \sqrt d \bigl(1 - \tfrac{1}{4d} + \tfrac{1}{21 d^2}\bigr) \\
    p_c &\leftarrow (1 - c_c) p_c + h_\sigma \sqrt{c_c (2 - c_c) \mu_\text{eff}}\; \frac{m_{k+1} - m_k}{\sigma_k} \\
    C_{k+1} &= \bigl(1 - c_1 - c_\mu + (1 - h_\sigma) c_1 c_c (2 - c_c)\bigr) C_k + c_1 p_c p_c^\top
        + c_\mu \textstyle\sum_i w_i y_i y_i^\top \\
    \sigma_{k+1} &= \sigma_k \exp\Bigl(\min\bigl(1, \tfrac{c_\sigma}{d_\sigma}
        (\lVert p_\sigma \rVert / \chi_d - 1)\bigr)\Bigr)

with :math:`c_\sigma = \frac{\mu_\text{eff} + 2}{d + \mu_\text{eff} + 5}`, :math:`d_\sigma = 1 + 2 \max\bigl(0,
\sqrt{\frac{\mu_\text{eff} - 1}{d + 1}} - 1\bigr) + c_\sigma`, :math:`c_c = \frac{4 + \mu_\text{eff}/d}{d + 4 +
2\mu_\text{eff}/d}`, :math:`c_1 = \frac{2}{(d + 1.3)^2 + \mu_\text{eff}}` and :math:`c_\mu = \min\bigl(1 - c_1,
\frac{2 (\mu_\text{eff} - 2 + 1/\mu_\text{eff})}{(d + 2)^2 + \mu_\text{eff}}\bigr)`, where :math:`g` counts the
updates since the restart and :math:`\mu_\text{eff}` is the selection's (the tutorial's constants depend on it).
With ``active=True`` (the default, as in pycma) the update is active CMA-ES's (tutorial eqs. 46–47 and 53): the
worst :math:`N - \lfloor N/2 \rfloor` points ranked (failed evaluations left out), :math:`\xi_{j}`, also enter
the rank-:math:`\mu` term, with negative weights :math:`w_j \propto \ln\frac{N+1}{2} - \ln j` scaled to the sum
:math:`-\min(1 + c_1/c_\mu, 1 + 2\mu^-_\text{eff}/(\mu_\text{eff} + 2), (1 - c_1 - c_\mu)/(d c_\mu))` and
steps rescaled to the Mahalanobis length :math:`\sqrt d`, :math:`y_j \sqrt d / \lVert C_k^{-1/2} y_j \rVert`;
the decay of :math:`C_k` is then :math:`1 - c_1 - c_\mu \sum_{\text{all}} w`. It shrinks :math:`C` along the
directions that failed, which on ill-conditioned problems learns the shape several times sooner.
With ``learn="tribes"`` only the tribes are ranked and learnt from (the alliances still compete for the best
point); with the alliance phase off (``step_cap=0``: no token is ever passed, as in the ablation) and ``learn=
"tribes"``, ``mean="recombination"``, ``elitist=False``, an iteration is one generation of CMA-ES.

**Restarts** (IPOP, Auger & Hansen 2005). A search ends when :math:`\sigma_k \max_j \sqrt{C_{jj}} < ` ``tolx``,
when the condition number of :math:`C` passes :math:`10^{14}`, or when the best objective has improved by no more
than ``tolfun`` over the last :math:`10 + \lceil 30 d / N \rceil` iterations; the next starts from a fresh mean
(uniform in the box, or ``x0``), :math:`\sigma = ` ``sigma0``, :math:`C = I`, with ``tribe_growth`` times the
tribes (at most ``max_tribes``). The run's result is the best point ever evaluated.

**The hard limit.** Joins are decided by the paper's rule, so every alliance formed is within every limit;
with ``infeasible="violation"``, while no feasible point is known strength is minus the total relative excess and
a join needs only to lower it on both sides (as in :mod:`alliance.optim.adaptive`), so that alliances travel
towards the feasible region while the distribution, ranked feasible-first, follows them.

:math:`C` is decomposed once per iteration, by Jacobi rotations started from the last decomposition
(:func:`jacobi_eigh`, elementwise arithmetic, so that a run does not depend on the CPU's BLAS kernels as LAPACK's
would); an iteration costs :math:`O(d^3 + N d^2)` besides its evaluations.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_setting, check_start
from alliance.optim._rng import Seed
from alliance.optim.alliance import (
    MAX_TRIBES,
    AllianceAlgorithm,
    AllianceConfig,
    Iteration,
    Members,
    Value,
    excess_value,
)
from alliance.optim.problem import Evaluation, Problem, rank_key

__all__ = ["CMAAllianceAlgorithm", "CMAAllianceConfig", "CovarianceModel", "default_tribes", "jacobi_eigh"]

MEAN_MODES = ("recombination", "winner")
LEARN_MODES = ("all", "tribes")
INFEASIBLE_MODES = ("hard", "violation")

#: Condition number of the covariance past which a search restarts (pycma's ``tolconditioncov``).
MAX_CONDITION = 1e14


def default_tribes(dim: int) -> int:
    r"""CMA-ES's population size, :math:`4 + \lfloor 3 \ln d \rfloor`: the number of tribes when none is given."""
    return 4 + int(3 * math.log(dim))


@dataclass(frozen=True)
class CMAAllianceConfig(AllianceConfig):
    """Settings of the covariance-adapted Alliance Algorithm (module docstring); the paper's are inherited.

    Attributes:
        n_tribes: Tribes per iteration, :math:`N`; ``None``: :func:`default_tribes` of the dimension.
        step_cap: Token passes per iteration; ``None``: :math:`N`, one per tribe (the paper's cap,
            :math:`50 N^2`, lets the alliance phase take five times the tribes' evaluations, and the search
            gets that many times fewer updates); 0: the alliance phase is off, the method is an evolution
            strategy.
        sigma0: Initial step size, as a fraction of each variable's range, in (0, 1].
        mean: ``"recombination"``: the new mean is the weighted mean of the best points (CMA-ES's);
            ``"winner"``: it is the best point since the restart, the winning alliance.
        learn: ``"all"``: tribes and alliances are ranked and learnt from; ``"tribes"``: the tribes only.
        active: Active CMA: the worst :math:`N - \\lfloor N/2 \\rfloor` points of an iteration get negative
            weights in the covariance update, which then shrinks along the directions that failed.
        infeasible: ``"violation"``: while no feasible point is known, joins compare total excess over the
            limits; ``"hard"``: the paper's rule throughout.
        tolx: A search restarts when its step size times the largest standard deviation, in normalized units,
            falls below this.
        tolfun: ... or when its best objective improved by no more than this over the last
            :math:`10 + \\lceil 30 d/N \\rceil` iterations.
        tribe_growth: Factor on the number of tribes at each restart (>= 1; 1 restarts with as many).
        max_tribes: Most tribes after restarts; ``None``: 16 times the first number.
        x0: Optional starting mean, in the problem's units; ``None``: drawn uniformly in the box.
    """

    n_tribes: int | None = None  # type: ignore[assignment]  # resolved with the problem's dimension
    replace: str = "none"
    step_cap: int | None = None  # None: N steps per iteration
    sigma0: float = 0.3
    mean: str = "recombination"
    learn: str = "all"
    active: bool = True
    infeasible: str = "violation"
    tolx: float = 1e-11
    tolfun: float = 1e-12
    tribe_growth: float = 2.0
    max_tribes: int | None = None
    x0: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        # the paper's checks, on stand-ins for what this method allows beyond them: no number of tribes yet
        # (it comes with the problem's dimension) and a step cap of 0 (the alliance phase off)
        tribes, cap = self.n_tribes, self.step_cap
        object.__setattr__(self, "n_tribes", 2 if tribes is None else tribes)
        object.__setattr__(self, "step_cap", None if cap == 0 and not isinstance(cap, bool) else cap)
        try:
            super().__post_init__()
        finally:
            object.__setattr__(self, "n_tribes", tribes)
            object.__setattr__(self, "step_cap", cap)
        check_setting("sigma0", self.sigma0, lambda v: 0.0 < v <= 1.0, "a fraction of the range in (0, 1]")
        if self.mean not in MEAN_MODES:
            raise ConfigError(f"mean must be one of {MEAN_MODES}, got {self.mean!r}")
        if not isinstance(self.active, bool):
            raise ConfigError(f"active must be True or False, got {self.active!r}")
        if self.learn not in LEARN_MODES:
            raise ConfigError(f"learn must be one of {LEARN_MODES}, got {self.learn!r}")
        if self.infeasible not in INFEASIBLE_MODES:
            raise ConfigError(f"infeasible must be one of {INFEASIBLE_MODES}, got {self.infeasible!r}")
        check_setting("tolx", self.tolx, lambda v: v >= 0.0, "a number >= 0")
        check_setting("tolfun", self.tolfun, lambda v: v >= 0.0, "a number >= 0")
        check_setting("tribe_growth", self.tribe_growth, lambda v: v >= 1.0, "a number >= 1")
        first = self.n_tribes if self.n_tribes is not None else 2
        if self.max_tribes is not None and (
            isinstance(self.max_tribes, bool) or not isinstance(self.max_tribes, int) or self.max_tribes < first
        ):
            raise ConfigError(f"max_tribes must be an integer >= n_tribes ({first}), got {self.max_tribes!r}")
        if self.x0 is not None:
            object.__setattr__(self, "x0", tuple(check_start(self.x0).tolist()))

    @property
    def max_steps(self) -> int:
        """The effective per-iteration step cap: ``step_cap``, by default one token pass per tribe, :math:`N`
        (0: the alliance phase is off)."""
        if self.step_cap is not None:
            return self.step_cap
        return self.n_tribes or 2


class CovarianceModel:
    """The normal distribution :math:`\\mathcal N(m, \\sigma^2 C)` of CMA-ES and its update (module docstring).

    Args:
        mean: Initial mean :math:`m` (normalized units).
        sigma: Initial step size :math:`\\sigma`.

    Attributes:
        mean, sigma, C, ps, pc: The state; ``B``, ``D``: the eigen-decomposition :math:`C = B D^2 B^\\top`.
        updates: Updates made, :math:`g`.
    """

    def __init__(self, mean: np.ndarray, sigma: float) -> None:
        d = len(mean)
        self.dim = d
        self.mean = np.array(mean, dtype=float)
        self.sigma = float(sigma)
        self.C = np.eye(d)
        self.B = np.eye(d)
        self.D = np.ones(d)
        self.ps = np.zeros(d)
        self.pc = np.zeros(d)
        self.updates = 0
        self.chi = math.sqrt(d) * (1.0 - 1.0 / (4.0 * d) + 1.0 / (21.0 * d * d))
        self.max_length = math.sqrt(d) + 2.0 * d / (d + 2.0)

    @staticmethod
    def weights(n: int, mu: int) -> np.ndarray:
        """The positive recombination weights of the ``mu`` best of ``n``, summing to 1."""
        raw = np.array([math.log((n + 1) / 2.0) - math.log(i) for i in range(1, mu + 1)])
        return raw / raw.sum()

    def active_weights(self, n: int, mu: int, c1: float, cmu: float) -> np.ndarray:
        """The negative weights of ranks ``mu + 1 .. n`` of active CMA-ES (tutorial, eq. 53), worst last.

        Raw weights :math:`\\ln\\frac{n+1}{2} - \\ln i` for :math:`i > \\mu`, scaled to the sum
        :math:`-\\min(1 + c_1/c_\\mu,\\; 1 + 2\\mu^-_\\text{eff}/(\\mu_\\text{eff} + 2),\\;
        (1 - c_1 - c_\\mu)/(d\\, c_\\mu))`: no decay of :math:`C`, a learning rate within the selection's, and
        :math:`C` positive definite.
        """
        raw = np.array([math.log((n + 1) / 2.0) - math.log(i) for i in range(1, n + 1)])
        positive, negative = raw[:mu], raw[mu:]
        if not len(negative) or negative.sum() >= 0.0:
            return np.zeros(len(negative))
        mueff = float(positive.sum() ** 2 / (positive**2).sum())
        mueff_minus = float(negative.sum() ** 2 / (negative**2).sum())
        limit = min(1.0 + c1 / cmu, 1.0 + 2.0 * mueff_minus / (mueff + 2.0), (1.0 - c1 - cmu) / (self.dim * cmu))
        return negative * (limit / float(-negative.sum()))

    def constants(self, mueff: float) -> dict[str, float]:
        """The tutorial's default learning rates and damping for a selection of weight ``mueff``."""
        d = self.dim
        cs = (mueff + 2.0) / (d + mueff + 5.0)
        c1 = 2.0 / ((d + 1.3) ** 2 + mueff)
        return {
            "cs": cs,
            "damps": 1.0 + 2.0 * max(0.0, math.sqrt((mueff - 1.0) / (d + 1.0)) - 1.0) + cs,
            "cc": (4.0 + mueff / d) / (d + 4.0 + 2.0 * mueff / d),
            "c1": c1,
            "cmu": min(1.0 - c1, 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((d + 2.0) ** 2 + mueff)),
        }

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws :math:`m + \\sigma B D z` (rows), unclipped."""
        z = rng.standard_normal((n, self.dim))
        # elementwise products summed, not ``@``: the BLAS kernel the CPU picks rounds ``@`` its own way
        return self.mean + self.sigma * ((z * self.D)[:, None, :] * self.B[None, :, :]).sum(axis=2)

    def inverse_sqrt(self, v: np.ndarray) -> np.ndarray:
        """:math:`C^{-1/2} v`."""
        along = (self.B * np.asarray(v, dtype=float)[:, None]).sum(axis=0) / self.D
        return (self.B * along[None, :]).sum(axis=1)

    def repaired(self, y: np.ndarray) -> np.ndarray:
        """``y`` shortened, where needed, to the Mahalanobis length :attr:`max_length` (pycma's repair)."""
        length = _norm(self.inverse_sqrt(y))
        return y * (self.max_length / length) if length > self.max_length else y

    def update(
        self,
        selected: np.ndarray,
        weights: np.ndarray,
        new_mean: np.ndarray | None = None,
        constants: dict[str, float] | None = None,
        worst: np.ndarray | None = None,
        negative_weights: np.ndarray | None = None,
    ) -> None:
        """One update from the selected points (rows, best first) with their ``weights``.

        Args:
            selected: The :math:`\\mu` best points, in normalized units.
            weights: Their recombination weights (summing to 1).
            new_mean: The new mean, when it is not the weighted mean (``mean="winner"``); the paths then count
                the shift as one selected step (:math:`\\mu_\\text{eff} = 1`).
            constants: Learning rates as :meth:`constants` gives them; by default the tutorial's.
            worst: With active CMA, the worst points (rows, in rank order), whose steps make :math:`C` smaller.
            negative_weights: Their weights (negative), as :meth:`active_weights` gives them.
        """
        y = np.array([self.repaired(row) for row in (selected - self.mean) / self.sigma])
        mueff = 1.0 / float((weights**2).sum())
        c = constants if constants is not None else self.constants(mueff)
        if new_mean is None:
            shift = (weights[:, None] * y).sum(axis=0)
            path_mueff = mueff
        else:
            shift = self.repaired((np.asarray(new_mean, dtype=float) - self.mean) / self.sigma)
            path_mueff = 1.0
        cs, cc, c1, cmu = c["cs"], c["cc"], c["c1"], c["cmu"]
        self.ps = (1.0 - cs) * self.ps + math.sqrt(cs * (2.0 - cs) * path_mueff) * self.inverse_sqrt(shift)
        self.updates += 1
        norm_ps = _norm(self.ps)
        hsig = norm_ps / math.sqrt(1.0 - (1.0 - cs) ** (2 * self.updates)) < (1.4 + 2.0 / (self.dim + 1)) * self.chi
        self.pc = (1.0 - cc) * self.pc + (math.sqrt(cc * (2.0 - cc) * path_mueff) * shift if hsig else 0.0)
        rank_mu = (weights[:, None, None] * (y[:, :, None] * y[:, None, :])).sum(axis=0)
        total = float(weights.sum())
        if worst is not None and len(worst):  # active CMA: the worst steps, scaled to length sqrt(d), pushed away
            negative = np.asarray(negative_weights, dtype=float)
            z = (np.asarray(worst, dtype=float) - self.mean) / self.sigma  # mean, sigma, B, D: still the old ones
            scale = np.array([self.dim / max(_norm(self.inverse_sqrt(row)) ** 2, 1e-300) for row in z])
            rank_mu = rank_mu + ((negative * scale)[:, None, None] * (z[:, :, None] * z[:, None, :])).sum(axis=0)
            total += float(negative.sum())
        decay = 1.0 - c1 - cmu * total + (0.0 if hsig else c1 * cc * (2.0 - cc))
        self.C = decay * self.C + c1 * np.outer(self.pc, self.pc) + cmu * rank_mu
        self.C = (self.C + self.C.T) / 2.0
        self.mean = self.mean + self.sigma * shift
        self.sigma *= math.exp(min(1.0, (cs / c["damps"]) * (norm_ps / self.chi - 1.0)))
        self.decompose()

    @property
    def condition(self) -> float:
        """The condition number of :math:`C`."""
        return float((self.D.max() / self.D.min()) ** 2)

    @property
    def spread(self) -> float:
        """:math:`\\sigma \\max_j \\sqrt{C_{jj}}`: the largest standard deviation, in normalized units."""
        return self.sigma * float(np.sqrt(np.diag(self.C)).max())

    def decompose(self) -> None:
        """Recompute :attr:`B` and :attr:`D` from :attr:`C` (after :attr:`C` was set), by :func:`jacobi_eigh`
        started from the current :attr:`B`."""
        values, vectors = jacobi_eigh(self.C, self.B)
        self.D = np.sqrt(np.maximum(values, 1e-300))
        self.B = vectors


def _norm(v: np.ndarray) -> float:
    """The Euclidean length, without the BLAS's ``dot`` (``numpy.linalg.norm``'s), whose kernel rounds its own way."""
    return math.sqrt(float((v * v).sum()))


def _product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` as elementwise products summed, whatever BLAS kernel the CPU picks."""
    return (a[:, :, None] * b[None, :, :]).sum(axis=1)


def jacobi_eigh(matrix: np.ndarray, start: np.ndarray, sweeps: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and eigenvectors (columns) of the symmetric ``matrix`` by cyclic Jacobi rotations.

    Started from an orthogonal ``start`` that nearly diagonalizes it (the last decomposition, when :math:`C`
    moved a little), it takes one or two sweeps. Written in elementwise operations and ``math.sqrt``, never
    LAPACK, whose ``syevd`` rounds by the BLAS kernel the CPU picks, so that the same seed gives the same run
    on any machine (``numpy.linalg.eigh`` would not).
    """
    d = len(matrix)
    v = start.copy()
    a = _product(v.T, _product(matrix, v))
    a = (a + a.T) / 2.0
    for _ in range(sweeps):
        rotated = False
        for p in range(d - 1):
            for q in range(p + 1, d):
                apq, app, aqq = float(a[p, q]), float(a[p, p]), float(a[q, q])
                if apq == 0.0:
                    continue
                g = 100.0 * abs(apq)
                if abs(app) + g == abs(app) and abs(aqq) + g == abs(aqq):
                    a[p, q] = a[q, p] = 0.0  # negligible beside both diagonal entries, to the last digit
                    continue
                rotated = True
                theta = (aqq - app) / (2.0 * apq)
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                col_p, col_q = a[:, p].copy(), a[:, q].copy()
                a[:, p], a[:, q] = c * col_p - s * col_q, s * col_p + c * col_q
                row_p, row_q = a[p, :].copy(), a[q, :].copy()
                a[p, :], a[q, :] = c * row_p - s * row_q, s * row_p + c * row_q
                a[p, q] = a[q, p] = 0.0  # what the rotation makes it, without its rounding
                vec_p, vec_q = v[:, p].copy(), v[:, q].copy()
                v[:, p], v[:, q] = c * vec_p - s * vec_q, s * vec_p + c * vec_q
        if not rotated:
            break
    return np.diag(a).copy(), v


class CMAAllianceAlgorithm(AllianceAlgorithm):
    """The covariance-adapted Alliance Algorithm (module docstring), driven by ask/tell like the paper's.

    Args:
        problem: The problem to minimize.
        budget: Maximum number of evaluations.
        seed: Seed of the random stream.
        config: A :class:`CMAAllianceConfig`; or give its fields as keyword options.

    Example:
        >>> from alliance import Problem, minimize
        >>> ellipsoid = Problem([(-5, 5)] * 6, lambda x: float(sum(10 ** (3 * i / 5) * v * v for i, v in enumerate(x))))
        >>> cma = minimize(ellipsoid, "alliance-cma", budget=3000, seed=0)
        >>> adaptive = minimize(ellipsoid, "alliance-adaptive", budget=3000, seed=0)
        >>> bool(cma.objective < adaptive.objective)
        True
    """

    method = "alliance-cma"
    label = "covariance-adapted Alliance Algorithm"
    config_class = CMAAllianceConfig
    config: CMAAllianceConfig

    def __init__(
        self, problem: Problem, budget: int, seed: Seed = 0, config: CMAAllianceConfig | None = None, **options: Any
    ) -> None:
        if config is None and not options.get("n_tribes"):
            try:
                config = CMAAllianceConfig(**{**options, "n_tribes": default_tribes(problem.dim)})
            except TypeError as exc:
                known = ", ".join(CMAAllianceConfig.__dataclass_fields__)
                raise ConfigError(f"unknown {self.label} option: {exc}; known options: {known}") from None
            options = {}
        elif config is not None and config.n_tribes is None:
            config = dataclasses.replace(config, n_tribes=default_tribes(problem.dim))
        super().__init__(problem, budget, seed, config, **options)
        cfg = self.config
        self._first_tribes = int(cfg.n_tribes or 2)
        most = cfg.max_tribes if cfg.max_tribes is not None else 16 * self._first_tribes
        self._most = min(most, MAX_TRIBES)
        self._check_size(self._most, "max_tribes")
        self._n = self._first_tribes
        self._span = problem.upper - problem.lower
        self._x0 = None if cfg.x0 is None else check_start(cfg.x0, problem.lower, problem.upper)
        self._model = CovarianceModel(self._start_mean(), cfg.sigma0)
        self._scored: list[tuple[tuple, np.ndarray, bool]] = []  # this iteration's (rank key, ξ, is a tribe)
        self._search_key: tuple = (3, math.inf, math.inf)  # the best since the restart
        self._search_x: np.ndarray | None = None
        self._search_eval: Evaluation | None = None
        self._best_trail: list[float] = []  # the best objective since the restart, after each iteration
        self._phase_one = False
        self._restarts = 0
        self._sigmas: list[float] = []

    def _start_mean(self) -> np.ndarray:
        if self._x0 is not None:
            return (self._x0 - self.problem.lower) / self._span
        return self.rng.uniform(0.0, 1.0, size=self.problem.dim)

    # -- hooks of the paper's algorithm ---------------------------------------------------------------
    def _value_of(self, evaluation: Evaluation) -> Value:
        if not self._phase_one or evaluation.failed:
            return super()._value_of(evaluation)
        return excess_value(evaluation, self.problem.resource_limits)

    def _stored(self, members: Members, point: np.ndarray, evaluation: Evaluation) -> None:
        key = rank_key(evaluation, self.problem.resource_limits)
        self._scored.append((key, (point - self.problem.lower) / self._span, len(members) == 1))
        if key < self._search_key:
            self._search_key, self._search_x, self._search_eval = key, point.copy(), evaluation

    def _new_iteration(self) -> Iteration:
        cfg, problem = self.config, self.problem
        d = problem.dim
        self.iteration += 1
        self._evals_per_iteration.append(0)
        if self.iteration > 0:
            self._learn()
        self._scored = []
        self._sigmas.append(self._model.sigma)
        self._phase_one = cfg.infeasible == "violation" and self._search_key[0] != 0 and self.iteration > 0
        elite = None
        if cfg.elitist and self._search_x is not None and self._search_eval is not None:
            elite = (self._search_x, self._search_eval)
        first = 1 if elite is not None else 0
        n = self._n
        xi = np.clip(self._model.sample(self.rng, n - first), 0.0, 1.0)
        points = np.empty((n, d))
        points[first:] = problem.lower + xi * self._span
        if elite is not None:
            points[0] = elite[0]
        it_config = dataclasses.replace(cfg, n_tribes=n, step_cap=cfg.step_cap if cfg.step_cap is not None else n)
        self._box = (points.min(axis=0), points.max(axis=0))
        self._side = self._box[1] - self._box[0]
        it = self._it = Iteration(it_config, problem, self.iteration, self._box, points)
        if elite is not None:
            it.values[frozenset((0,))] = self._value_of(elite[1])
        return it

    def _learn(self) -> None:
        """Update the distribution from the iteration that ended; restart it when the search has ended."""
        cfg, model = self.config, self._model
        scored = self._scored if cfg.learn == "all" else [s for s in self._scored if s[2]]
        scored = sorted(scored, key=lambda s: s[0])
        mu = min(len(scored), max(1, self._n // 2))
        if mu >= 1:
            weights = model.weights(self._n, mu)
            selected = np.array([s[1] for s in scored[:mu]])
            winner = None
            if cfg.mean == "winner" and self._search_x is not None:
                winner = (self._search_x - self.problem.lower) / self._span
            worst, negative = None, None
            if cfg.active:
                full = max(1, self._n // 2)
                c = model.constants(1.0 / float((weights**2).sum()))
                negative = model.active_weights(self._n, full, c["c1"], c["cmu"])
                ranked = [s for s in scored[mu:] if s[0][0] != 2]  # a failed evaluation says nothing of its point
                k = min(len(negative), len(ranked))
                worst = np.array([s[1] for s in ranked[len(ranked) - k :]]).reshape(k, -1)
                negative = negative[len(negative) - k :]
            model.update(selected, weights, new_mean=winner, worst=worst, negative_weights=negative)
            model.mean = np.clip(model.mean, 0.0, 1.0)
        self._best_trail.append(self._search_key[1] if self._search_key[0] == 0 else math.inf)
        if self._search_ended():
            self._restart()

    def _search_ended(self) -> bool:
        cfg, model = self.config, self._model
        if not (np.all(np.isfinite(model.C)) and math.isfinite(model.sigma)) or model.sigma <= 0.0:
            return True
        if model.spread < cfg.tolx or model.condition > MAX_CONDITION:
            return True
        window = 10 + math.ceil(30 * self.problem.dim / self._n)
        if len(self._best_trail) > window:
            before, now = self._best_trail[-window - 1], self._best_trail[-1]
            if math.isfinite(before) and before - now <= cfg.tolfun:
                return True
        return False

    def _restart(self) -> None:
        self._restarts += 1
        self._n = min(self._most, max(self._n, math.ceil(self._n * self.config.tribe_growth)))
        self._model = CovarianceModel(self._start_mean(), self.config.sigma0)
        self._search_key, self._search_x, self._search_eval = (3, math.inf, math.inf), None, None
        self._best_trail = []

    @property
    def restarts(self) -> int:
        """How many restarts the run has made."""
        return self._restarts

    @property
    def model(self) -> CovarianceModel:
        """The distribution the next iteration's tribes are drawn from."""
        return self._model

    def _result_extra(self) -> dict[str, Any]:
        extra = super()._result_extra()
        extra["extra"] = {**extra["extra"], "restarts": self._restarts, "sigma": tuple(self._sigmas)}
        return extra
