"""``IntrospectionHMM.fit`` against values recorded from an earlier implementation.

The reference file ``data/fit_reference.json`` was written by running this module as a
script (``python3 test/unit/hmm/test_fit_reference.py --record``) on the code *before*
``_fit`` was split into named steps; the test checks that the ELBO trace, the move
counts and the learned parameters are unchanged.  Three small seeded cases cover
memoized VB with moves (sHDP, VAR(1)), plain VB on a finite Gaussian HMM without
standardisation or robust scoring, and robust scoring with a dead and a sometimes-stuck
sensor.  Re-recorded on purpose when the model changed (issue 12: the VAR(1) prior's
first-difference scatter -- the memoVB case keeps the earlier "covdata" prior and its numbers --
and the dead-sensor rule that keeps a live channel's flat stretches as data).
"""

import json
import os
import sys

import numpy as np
import pytest

from smach_recovery.hmm import IntrospectionHMM
from smach_recovery.hmm.synth import random_var_params, sample_switching_var

REFERENCE = os.path.join(os.path.dirname(__file__), "data", "fit_reference.json")
SEED = 2026
# agreement with the recorded numbers: the same machine reproduces them exactly, another CPU
# (OpenBLAS picks its kernels per CPU: recorded on Intel, 2.4e-9 apart on AMD EPYC) differs in
# the last bits, which the fit's iterations amplify a little; an algorithm change moves them by
# far more than 1e-6
RTOL, ATOL = 1e-6, 1e-9


def _data(dead=False):
    rng = np.random.default_rng(SEED)
    A, S = random_var_params(3, 2, rng, radius=0.9, noise=(0.05, 0.2))
    seqs = [sample_switching_var(A, S, 120, rng, p_stay=0.97)[0] for _ in range(4)]
    if dead:
        for i, s in enumerate(seqs):
            s = np.column_stack([s, np.full(s.shape[0], 0.25)])   # a dead sensor
            s[30 + 5 * i:40 + 5 * i, 0] = s[30 + 5 * i, 0]         # a stuck run on sensor 0
            seqs[i] = s
    return seqs


CASES = {
    "shdp_ar1_memovb": (dict(alloc="shdp", obs="ar1", algo="memovb", n_states=4, max_states=6,
                             n_batches=3, max_iter=15, random_state=0, prior_cov="covdata", outlier_rate=1e-4), False),
    "shdp_ar1_memovb_firstdiff": (dict(alloc="shdp", obs="ar1", algo="memovb", n_states=4, max_states=6,
                                       n_batches=3, max_iter=15, random_state=0, outlier_rate=1e-4), False),
    "hmm_gauss_vb_raw": (dict(alloc="hmm", obs="gauss", algo="vb", n_states=3, max_iter=20,
                              standardize=False, robust=False, random_state=1), False),
    "shdp_ar1_vb_dead": (dict(alloc="shdp", obs="ar1", algo="vb", n_states=3, max_iter=12,
                              random_state=2, outlier_rate=1e-4), True),
}


def _summary(model, seqs):
    out = {
        "elbo_history": model.elbo_history_, "elbo": model.elbo_, "n_iter": model.n_iter_,
        "n_states": model.n_states_, "moves_accepted": model.moves_accepted_,
        "moves_proposed": model.moves_proposed_, "score": model.score(seqs),
    }
    for name in ("startprob_", "transmat_", "means_", "covars_", "shift_", "scale_",
                 "state_counts_", "init_cov_", "known_", "stuck_run_"):
        out[name] = np.asarray(getattr(model, name), dtype=float).tolist()
    return out


def _fit(case):
    params, dead = CASES[case]
    seqs = _data(dead)
    return _summary(IntrospectionHMM(**params).fit(seqs), seqs)


def _record():
    ref = {case: _fit(case) for case in CASES}
    with open(REFERENCE, "w") as f:
        json.dump(ref, f, indent=1, sort_keys=True)
        f.write("\n")


@pytest.fixture(scope="module")
def reference():
    with open(REFERENCE) as f:
        return json.load(f)


@pytest.mark.parametrize("case", sorted(CASES))
def test_fit_matches_recorded_reference(case, reference):
    got, want = _fit(case), reference[case]
    assert sorted(got) == sorted(want)
    for key in ("n_iter", "n_states", "moves_accepted", "moves_proposed"):
        assert got[key] == want[key], key
    assert len(got["elbo_history"]) == len(want["elbo_history"])
    for key in sorted(set(got) - {"n_iter", "n_states", "moves_accepted", "moves_proposed"}):
        np.testing.assert_allclose(got[key], want[key], rtol=RTOL, atol=ATOL, err_msg=key)


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: test_fit_reference.py --record   (overwrites data/fit_reference.json)")
    _record()
