"""Shared fixtures of the hmm tests: small seeded switching-VAR data (warnings are errors: test/unit/conftest.py)."""

import numpy as np
import pytest

from smach_recovery.hmm.synth import random_var_params, sample_switching_var

SEED = 1234


def pytest_report_header(config):
    return f"hmm tests: numpy seed {SEED}"


@pytest.fixture(scope="session")
def switching_var():
    """3 well-separated VAR(1) regimes in D = 3; 6 training sequences of 250 steps."""
    rng = np.random.default_rng(SEED)
    D, K = 3, 3
    A = np.stack([0.9 * np.eye(D),
                  np.array([[0.0, 0.9, 0.0], [-0.9, 0.0, 0.0], [0.0, 0.0, 0.5]]),
                  -0.6 * np.eye(D)])
    S = np.stack([np.diag([0.05, 0.05, 0.05]) ** 2 * 4, np.eye(D) * 0.1 ** 2, np.eye(D) * 0.2 ** 2])
    train = [sample_switching_var(A, S, 250, rng, p_stay=0.97)[0] for _ in range(6)]
    test = [sample_switching_var(A, S, 120, rng, p_stay=0.97)[0] for _ in range(3)]
    return {"A": A, "S": S, "train": train, "test": test, "K": K, "D": D}


@pytest.fixture(scope="session")
def fitted(switching_var):
    from smach_recovery.hmm import IntrospectionHMM
    return IntrospectionHMM(n_states=10, random_state=0).fit(switching_var["train"])


@pytest.fixture(scope="session")
def classes():
    """Three classes of switching VAR processes (D = 4), train/test sequences per class."""
    rng = np.random.default_rng(SEED + 1)
    out = []
    for c in range(3):
        A, S = random_var_params(2, 4, rng, radius=0.9, noise=(0.05, 0.15))
        tr = [sample_switching_var(A, S, int(rng.integers(100, 200)), rng)[0] for _ in range(5)]
        te = [sample_switching_var(A, S, 80, rng)[0] for _ in range(4)]
        out.append((tr, te))
    return out
