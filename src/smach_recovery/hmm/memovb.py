r"""Memoized variational inference with birth, merge and delete moves.

After Hughes, Stephenson & Sudderth (NIPS 2015), "Scalable adaptation of state
complexity for nonparametric hidden Markov models".

The data are split into batches; the statistics of each batch's latest local
step are cached, the global statistics are their sum, and visiting a batch
replaces its statistics (subtract old, add new) followed by a global step.
Because every cached q(z_b) is a valid distribution, the ELBO of the summed
statistics is a valid bound at every point and each visit raises it.

After every lap (from ``moves_start_lap`` on) the moves are proposed; each
builds a candidate and is accepted only if its ELBO (or a lower bound on it)
is higher than the current ELBO:

* **birth** — the window of ``birth_window`` steps worst explained by its
  assigned states (lowest mean expected log-likelihood) seeds ``birth_states``
  fresh states (one by default: its statistics; with more, a small VB run on
  the window), appended with the window's entry/exit transitions; the
  candidate is pre-checked on the window alone, then refined by local steps on
  the window's batch (the other batches keep their cached q(z), which is still
  valid) and global steps;
* **merge** — pairs ranked by the exact gain of the observation part of the
  bound when their statistics are pooled (duplicates gain the Occam factor of
  one parameter set); the best untried pairs are proposed.  A merge needs no
  data pass: relabelling l as k makes the statistics exact sums, and the
  entropy of the relabelled q(z) is bounded below from the cached marginals,
  so the compared value is a lower bound on a valid ELBO;
* **delete** — the state with the least mass (below ``delete_frac`` of an
  average state) is removed: first by giving its mass to the best partner
  (the pass-free bound of a merge), else by removing it and letting a full
  local step reassign its data.
"""

import numpy as np
from scipy.special import xlogy

from ..errors import ConfigError
from .vb import ELBOMonitor, SeqBatch, total

__all__ = ["MemoVB"]


class MemoVB:
    """Memoized VB driver over a :class:`~smach_recovery.hmm.vb.Composite`.

    Parameters
    ----------
    comp : Composite
    batches : list of SeqBatch
    moves : tuple of str, subset of ("birth", "merge", "delete")
    max_laps : int
    tol : float
        Convergence threshold on the ELBO gain per time step per lap.
    max_states : int
        Births never grow the model beyond this.
    birth_states : int, default 1
        Fresh states fitted to the target window (those that keep mass are kept).
        One is best in practice: each new VAR state pays an Occam cost of
        ~D^2/2 log N nats, so several fresh states on one window rarely pay off.
    birth_window : int or None
        Window length; ``None`` -> ``max(10 * D, 200)`` (shorter sequences: all of it).
    birth_local_iters : int, default 8
        VB iterations of the fresh states on the window alone.
    birth_refine : int, default 6
        At most this many local (target batch) / global steps refine a birth proposal;
        refinement stops early once the proposal beats the current bound or its
        gain stalls (below a tenth of the remaining gap).
    n_merge : int, default 4
        Candidate pairs examined per merge attempt.
    max_merges_per_lap : int, default 4
        Merge attempts per lap (they need no data pass).
    delete_frac : float, default 0.2
    moves_start_lap : int, default 2
        Moves are proposed after this many laps.
    log : callable or None
        ``log(str)`` for move messages.
    """

    def __init__(self, comp, batches, moves=("birth", "merge", "delete"), max_laps=100,
                 tol=1e-5, max_states=10, birth_states=1, birth_window=None, birth_refine=6,
                 birth_local_iters=8,
                 n_merge=4, max_merges_per_lap=4, delete_frac=0.2, moves_start_lap=2, log=None):
        # the proposal of each move, by name (:meth:`_moves` decides the order)
        self._proposals = {"delete": self._try_delete, "merge": self._try_merge, "birth": self._try_birth}
        unknown = sorted(set(moves) - set(self._proposals))
        if unknown:
            raise ConfigError(f"moves must be a subset of {sorted(self._proposals)}, got unknown {unknown}")
        self.comp = comp
        self.batches = batches
        self.moves = tuple(moves) if comp.allocation.supports_moves else ()
        self.max_laps = max_laps
        self.tol = tol
        self.max_states = max_states
        self.birth_states = birth_states
        D = batches[0].D
        self.birth_window = birth_window or max(10 * D, 200)
        self.birth_local_iters = birth_local_iters
        self.birth_refine = birth_refine
        self.n_merge = n_merge
        self.max_merges_per_lap = max_merges_per_lap
        self.delete_frac = delete_frac
        self.moves_start_lap = moves_start_lap
        self.log = log or (lambda msg: None)
        self.n_steps = sum(b.n_steps for b in batches)
        self.accepted = {"birth": 0, "merge": 0, "delete": 0}
        self.proposed = {"birth": 0, "merge": 0, "delete": 0}

    # ------------------------------------------------------------------ core
    def _full_pass(self, glob, n_refine):
        """n_refine × (local step on every batch, global step) -> (elbo, glob, stats, resp)."""
        for _ in range(n_refine):
            out = [self.comp.local_step(b, glob, return_resp=True) for b in self.batches]
            stats = [o[0] for o in out]
            resp = [o[1] for o in out]
            ss = total(stats)
            glob = self.comp.global_step(ss, glob.alloc.beta)
        return self.comp.elbo(ss, glob), glob, stats, resp

    def run(self, glob, stats):
        """Run memoized VB from globals ``glob`` and per-batch statistics ``stats``.

        Returns
        -------
        glob : Globals
        monitor : ELBOMonitor
        stats : list of SuffStats
        """
        mon = ELBOMonitor(self.tol, self.n_steps)
        self.stats = list(stats)
        self.resp = [None] * len(self.batches)
        self._tried_merge = set()
        self._tried_delete = set()
        self._birth_fail = 0
        self._tried_windows = set()
        self.n_laps = 0
        for lap in range(self.max_laps):
            for i, b in enumerate(self.batches):
                self.stats[i], self.resp[i] = self.comp.local_step(b, glob, return_resp=True)
                glob = self.comp.global_step(total(self.stats), glob.alloc.beta)
            L = self.comp.elbo(total(self.stats), glob)
            mon.report(L)
            self.n_laps = lap + 1
            changed = False
            if self.moves and lap + 1 >= self.moves_start_lap:
                glob, L, changed = self._moves(glob, L, mon)
            if (not changed and mon.converged
                    and (not self.moves or lap + 1 >= self.moves_start_lap)):
                break
        return glob, mon, self.stats

    def _accept(self, name, L_new, glob, stats, resp, mon):
        self.stats, self.resp = stats, resp
        self.accepted[name] += 1
        self._tried_merge.clear()
        self._tried_delete.clear()
        self._birth_fail = 0
        mon.report(L_new)
        return glob, L_new

    def _moves(self, glob, L, mon):
        """One round of proposals: a delete, up to ``max_merges_per_lap`` merges, a birth."""
        changed = False
        plan = ["delete"] + ["merge"] * self.max_merges_per_lap + ["birth"]
        merge_failed = False
        for name in plan:
            if name not in self.moves or (name == "merge" and merge_failed):
                continue
            res = self._proposals[name](glob, L)
            if res is None:
                merge_failed = merge_failed or name == "merge"
                continue
            L_new, g_new, st, rp, what = res
            if L_new > L:
                self.log(f"accepted {name} {what}: K {glob.K} -> {g_new.K}, "
                         f"ELBO {L:.3f} -> {L_new:.3f}")
                glob, L = self._accept(name, L_new, g_new, st, rp, mon)
                changed = True
            else:
                self.log(f"rejected {name} {what}: ELBO {L:.3f} vs {L_new:.3f}")
                self._birth_fail += name == "birth"
                merge_failed = merge_failed or name == "merge"
        return glob, L, changed

    # ---------------------------------------------------------------- delete
    def _try_delete(self, glob, L):
        ss = total(self.stats)
        K = ss.K
        if K <= 1:
            return None
        N = ss["N"]
        order = [k for k in np.argsort(N) if (int(k), K) not in self._tried_delete]
        if not order:
            return None
        k = int(order[0])
        if N[k] > self.delete_frac * self.n_steps / K:
            return None
        self._tried_delete.add((k, K))
        self.proposed["delete"] += 1
        # (a) no data pass: give the state's mass to the partner that absorbs it best
        others = [j for j in range(K) if j != k]
        gains = self._merge_gains(ss, [(j, k) for j in others])
        j = others[int(np.argmax(gains))]
        L_new, g, st, rp = self._relabel(glob, j, k)
        if L_new > L:
            return L_new, g, st, rp, f"state {k} (N={N[k]:.1f}) into {j}"
        # (b) remove it and let a local step reassign its data freely
        beta = self.comp.allocation.beta_delete(glob.alloc.beta, [k]) if glob.alloc.beta is not None else None
        cand = self.comp.global_step(ss.remove_states([k]), beta)
        L_new, g, st, rp = self._full_pass(cand, 1)
        return L_new, g, st, rp, f"state {k} (N={N[k]:.1f})"

    # ----------------------------------------------------------------- merge
    def _merge_gains(self, ss, pairs):
        """Exact change of the observation bound when each pair's statistics are pooled."""
        obs, prior = self.comp.observation, self.comp.obs_prior
        names = ("N", "Sxx", "Sxu", "Suu")
        post = obs.posterior(prior, *(ss[n] for n in names))
        per_state = (-0.5 * ss["N"] * post.D * np.log(2 * np.pi) + post.log_normalizer()
                     - prior.log_normalizer()[0])
        k, l = np.array(pairs).T
        mer = [ss[n][k] + ss[n][l] for n in names]
        pm = obs.posterior(prior, *mer)
        merged = (-0.5 * mer[0] * pm.D * np.log(2 * np.pi) + pm.log_normalizer()
                  - prior.log_normalizer()[0])
        return merged - per_state[k] - per_state[l]

    def _merge_entropy_drop(self, k, l):
        """Per-batch upper bounds on the entropy lost by relabelling l as k.

        For the relabelled q'(z) = q(f(z)), H[q'] = H[q] - H[z | f(z)] and
        H[z | f(z)] <= sum_t H[z_t | f(z_t)] = sum_t -(r_k log(r_k/m) + r_l log(r_l/m)),
        m = r_k + r_l; so H[q] minus this is a lower bound on H[q']."""
        out = []
        for R in self.resp:
            rk, rl = R[:, k], R[:, l]
            m = rk + rl
            with np.errstate(divide="ignore", invalid="ignore"):
                h = -(xlogy(rk, rk / m) + xlogy(rl, rl / m))
            out.append(float(np.sum(np.where(m > 0, h, 0.0))))
        return out

    def _relabel(self, glob, k, l):
        """Candidate where state l's mass is given to k: exact summed statistics, entropy
        lowered by the bound of :meth:`_merge_entropy_drop`, globals re-optimised.

        Returns (lower bound on its ELBO, globals, per-batch stats, per-batch resp)."""
        drops = self._merge_entropy_drop(k, l)
        stats = []
        for st, d in zip(self.stats, drops):
            m = st.merge_states(k, l)
            m.set("entropy", float(st["entropy"]) - d, 0)
            stats.append(m)
        ss_m = total(stats)
        beta = (self.comp.allocation.beta_merge(glob.alloc.beta, k, l)
                if glob.alloc.beta is not None else None)
        g = self.comp.global_step(ss_m, beta)
        resp = []
        for R in self.resp:
            Rm = np.delete(R, l, axis=1)
            Rm[:, k if k < l else k - 1] = R[:, k] + R[:, l]
            resp.append(Rm)
        return self.comp.elbo(ss_m, g), g, stats, resp

    def _try_merge(self, glob, L):
        """Best untried pair whose merged bound beats L (no extra data pass).

        The merged statistics are exact sums (relabelling); the entropy uses the
        lower bound of :meth:`_merge_entropy_drop`, so the value compared is a
        lower bound on the ELBO of a valid q(z): accepting it never lowers the ELBO."""
        ss = total(self.stats)
        K = ss.K
        if K <= 1:
            return None
        pairs = [(k, l) for k in range(K) for l in range(k + 1, K) if (k, l, K) not in self._tried_merge]
        if not pairs:
            return None
        gains = self._merge_gains(ss, pairs)
        cands = sorted(((float(g), k, l) for g, (k, l) in zip(gains, pairs)), reverse=True)
        best = None
        for gain, k, l in cands[: self.n_merge]:
            self._tried_merge.add((k, l, K))
            self.proposed["merge"] += 1
            L_new, g, stats, resp = self._relabel(glob, k, l)
            res = (L_new, g, stats, resp, f"({k}, {l}) obs-gain {gain:.1f}")
            if best is None or L_new > best[0]:
                best = res
            if L_new > L:
                break
        return best

    # ----------------------------------------------------------------- birth
    def _worst_window(self, glob):
        """(batch index, flat start, length) of the worst-explained window."""
        W = self.birth_window
        best = None
        for i, b in enumerate(self.batches):
            E = self.comp.observation.expected_loglik(glob.obs, b.Y)
            s = np.sum(E * self.resp[i], axis=1)
            s[~b.modelled] = 0.0
            for start, T in zip(b.starts, b.lengths):
                w = min(W, int(T))
                if w < 3:
                    continue
                c = np.concatenate([[0.0], np.cumsum(s[start:start + T])])
                means = (c[w:] - c[:-w]) / w
                for j in np.argsort(means)[:3]:
                    key = (i, int(start + j) // max(w // 2, 1))
                    if key in self._tried_windows:
                        continue
                    cand = (means[j], i, int(start + j), w, key)
                    if best is None or cand[0] < best[0]:
                        best = cand
                    break
        return best

    def _embed(self, ss_loc, K):
        """Statistics of K empty states followed by the J states of ``ss_loc``."""
        J = ss_loc.K
        out = total(self.stats).append_states(J)
        for name in ("N", "Sxx", "Sxu", "Suu", "start"):
            a = np.zeros_like(out[name])
            a[K:] = ss_loc[name]
            out.set(name, a, 1)
        tr = np.zeros((K + J, K + J))
        tr[K:, K:] = ss_loc["trans"]
        out.set("trans", tr, 2)
        return out

    def _try_birth(self, glob, L):
        K = glob.K
        J = min(self.birth_states, self.max_states - K)
        if J <= 0 or self._birth_fail >= 3:
            return None
        win = self._worst_window(glob)
        if win is None:
            return None
        _, i, s0, w, key = win
        self._tried_windows.add(key)
        self.proposed["birth"] += 1
        b = self.batches[i]
        comp = self.comp
        # 1. a small VB fit of J fresh states to the target window alone
        sub = SeqBatch([b.X[s0:s0 + w]], comp.observation, 0.0, np.eye(b.D), live=[b.live[s0:s0 + w]])
        labels = np.minimum((np.arange(w) * J) // w, J - 1)
        ss_loc = comp.hard_stats(sub, labels, J)
        R_loc = np.zeros((w, J))
        R_loc[np.arange(w), labels] = 1.0
        if J > 1:
            g_loc = comp.global_step(ss_loc, comp.allocation.init_beta(J))
            for _ in range(self.birth_local_iters):
                ss_loc, R_loc = comp.local_step(sub, g_loc, return_resp=True)
                g_loc = comp.global_step(ss_loc, g_loc.alloc.beta)
        keep = np.flatnonzero(ss_loc["N"] + ss_loc["start"] > 1.0)
        if keep.size == 0:
            return None
        ss_loc = ss_loc.remove_states([k for k in range(J) if k not in set(keep.tolist())])
        J = ss_loc.K
        # 2. embed them next to the current states (with entry / exit transitions)
        ss = self._embed(ss_loc, K)
        R = self.resp[i]
        seq = int(np.searchsorted(b.starts, s0, side="right") - 1)
        seq_start, seq_end = b.starts[seq], b.starts[seq] + b.lengths[seq]
        zl = np.argmax(R_loc[:, keep], axis=1)
        tr = ss["trans"].copy()
        if s0 > seq_start:
            tr[int(np.argmax(R[s0 - 1])), K + zl[0]] += 1.0
        if s0 + w < seq_end:
            tr[K + zl[-1], int(np.argmax(R[s0 + w]))] += 1.0
        base = total(self.stats)
        tr[:K, :K] += base["trans"]
        ss.set("trans", tr, 2)
        for name in ("N", "Sxx", "Sxu", "Suu", "start"):
            a = ss[name].copy()
            a[:K] += base[name]
            ss.set(name, a, 1)
        beta = comp.allocation.beta_birth(glob.alloc.beta, J)
        cand = comp.global_step(ss, beta)
        # cheap pre-check on the window alone: the fresh states must win some of it
        if comp.local_step(sub, cand)["N"][K:].sum() < 1.0:
            self._birth_fail += 1
            self.log(f"rejected birth from window [{s0}, {s0 + w}) of batch {i}: loses its own window")
            return None
        # 3. refine on the target batch only: the other batches keep their cached q(z)
        #    (valid, with no mass on the fresh states), so the summed statistics still give
        #    a valid bound.  Stop once it beats the current one, stalls, or birth_refine
        #    passes are spent.
        others = [st.append_states(J) for st in self.stats]
        resp = [np.pad(R, ((0, 0), (0, J))) for R in self.resp]
        prev = -np.inf
        for _ in range(self.birth_refine):
            others[i], resp[i] = comp.local_step(b, cand, return_resp=True)
            ss_all = total(others)
            cand = comp.global_step(ss_all, cand.alloc.beta)
            L_new = comp.elbo(ss_all, cand)
            if np.sum(others[i]["N"][K:]) < 1.0:    # the fresh states died: nothing was born
                self._birth_fail += 1
                self.log(f"rejected birth from window [{s0}, {s0 + w}) of batch {i}: fresh states emptied")
                return None
            if L_new > L or (L_new - prev) < 0.1 * (L - L_new):
                break
            prev = L_new
        g, st, rp = cand, others, resp
        return L_new, g, st, rp, f"{J} states from window [{s0}, {s0 + w}) of batch {i}"
