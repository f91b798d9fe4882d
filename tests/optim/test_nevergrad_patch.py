"""The NumPy 2.4 workaround for Nevergrad's meta-model is scoped to our own calls (issue 12, item 5):
importing ``alliance.optim.ng`` or running a Nevergrad method leaves Nevergrad as it was."""

from __future__ import annotations

import pytest
from nevergrad.optimization import metamodel, optimizerlib

from alliance import Problem, minimize
from alliance.optim import ng as alliance_ng
from alliance.optim._rng import IsolatedGlobalRNG


def test_importing_and_running_leave_nevergrad_unpatched():
    original = optimizerlib.learn_on_k_best
    assert not getattr(original, "alliance_tolerant", False), "importing alliance.optim.ng patched Nevergrad"
    problem = Problem([(-5, 5)] * 2, lambda x: float(x @ x))
    minimize(problem, "nevergrad:MetaModel", budget=40, seed=0)
    assert optimizerlib.learn_on_k_best is original


def test_during_our_calls_a_meta_model_type_error_is_a_meta_model_failure():
    original = optimizerlib.learn_on_k_best
    with alliance_ng._nevergrad_call(IsolatedGlobalRNG(0)):
        with alliance_ng._nevergrad_call(IsolatedGlobalRNG(1)):  # nested (or another thread's): still patched
            assert optimizerlib.learn_on_k_best.alliance_tolerant
        patched = optimizerlib.learn_on_k_best
        assert patched.alliance_tolerant
    assert optimizerlib.learn_on_k_best is original

    def raising(*args, **kwargs):
        raise TypeError("only 0-dimensional arrays can be converted to Python scalars")  # NumPy 2.4's

    with pytest.raises(metamodel.MetaModelFailure, match="meta-model failed"):
        alliance_ng._tolerant(raising)()
    assert alliance_ng._tolerant(lambda a, b=0: a + b)(1, b=2) == 3
