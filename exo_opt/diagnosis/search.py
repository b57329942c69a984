"""The diagnosis workflow: locate the disagreement, rank candidates, add, refit, accept on
out-of-sample evidence, remove again, iterate to the noise floor.

1. Noise floor σ_c per channel (:func:`noise_floor`): the MAD of the recorded channel's third
   differences (:func:`exo_opt.signals.residuals.noise_floor_differences`; white sensor noise, the
   motion contributes (2πf·dt)³ of its amplitude), plus the noise of the plant's noisy inputs
   propagated through the model (at the identified geometry once the nominal fit is done).
   The high-pass spectrum of the nominal residual
   (:func:`~exo_opt.signals.residuals.noise_floor_highpass`) is reported beside it.
2. Nominal fit (calibration engine, plant's free nominal parameters if any) and where it
   disagrees: RMS vs σ, Ljung–Box whiteness, every signature feature, lag, binned residual.
3. Candidates: every effect the plant hosts (or the problem's list). Those the excitation
   cannot test (sensitivity of a large effect below ``testable_chi2``, too short, no
   reversals) are reported as untested with the reason. The rest are screened by the score
   (Lagrange-multiplier) statistic of their parameters at "off" through the CasADi model
   (:meth:`~exo_opt.diagnosis.fitting.Fitter.score`); the significant ones form the pool,
   ranked by their score at the current model at each step.
4. The top ``fit_top`` candidates with a significant score are added and refitted (warm
   start, and a start at the effect's typical magnitude); the best by BIC (effective samples) must pass every test in :class:`Evidence`:
   BIC falls by ``bic_margin``; the blocked held-out χ² (``folds`` contiguous test blocks,
   trained on the rest with a gap) falls by ``heldout_margin`` in total and in at least half
   the folds (χ² divided by the plant's ``residual_spacing``, i.e. counted in independent
   samples, as the sensitivity of step 3 is); a 95 % interval (inflated for autocorrelation) excludes "off"; the estimate is
   physically plausible (inside the bounds, not pinned to a bound); block-bootstrap refits
   stay on the same side of "off" (``bootstrap`` moving-block resamples); the effect's
   signature amplitude falls below ``signature_gone`` σ or by a factor ``signature_drop``.
   When no single effect passes, the pairs of the top ``pair_top`` significant candidates
   are fitted together, and so is each of them that failed alone with every candidate
   significant at its own fit (:meth:`Workflow._masked_partners`: a partner the first one
   masked); the best pair is accepted if each member passes against the pair without it
   (:meth:`Workflow._try_pair`).
5. Backward pass: each earlier effect is removed and the rest refitted; it goes if BIC does
   not rise by ``bic_margin``. Iterate until every channel is at ``floor_ratio``·σ or no
   candidate passes.
6. Confounders: for each accepted effect, its confounders (and effects naming it as one) are
   fitted in its place; one better by more than ``ambiguity_margin`` that passes the evidence
   tests replaces it; one that is no more complex and whose BIC is within
   ``ambiguity_margin`` explains the data equally → verdict ``ambiguous``, both named.

Verdict: ``explained`` (every channel within ``explained_ratio``·σ, no ambiguity),
``ambiguous``, else ``unexplained``.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from exo_opt import effects as fx
from exo_opt.signals import residuals as rs
from exo_opt.errors import DataError
from exo_opt.diagnosis import signatures as sg
from exo_opt.diagnosis.fitting import Fit, Fitter, FitSettings
from exo_opt.diagnosis.plant import Plant, Recording, canonical


@dataclass
class DiagnosisSettings:
    """Thresholds of the workflow (see module docstring); χ² and BIC in their own units."""

    fit: FitSettings = field(default_factory=FitSettings)
    floor_ratio: float = 1.05
    explained_ratio: float = 1.3
    score_alpha: float = 1e-3
    fit_top: int = 6
    pair_top: int = 3
    bic_margin: float = 10.0
    heldout_margin: float = 10.0
    folds: int = 3
    bootstrap: int = 3
    bootstrap_block_s: float = 2.0
    signature_gone: float = 0.5
    signature_drop: float = 0.3
    ambiguity_margin: float = 6.0
    testable_chi2: float = 100.0
    min_samples: int = 200
    max_effects: int = 4
    seed: int = 0


@dataclass
class Evidence:
    """Numbers behind accepting (or rejecting) one effect."""

    delta_bic: float
    heldout_gain: float
    folds_improved: int
    folds: int
    interval_excludes_off: bool
    plausible: bool
    bootstrap_same_side: float
    bootstrap_spread: float
    signature_before: float
    signature_after: float
    score: float
    accepted: bool = False
    failed: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in self.__dict__.items()}


@dataclass
class Diagnosis:
    """What the workflow found (see :mod:`exo_opt.diagnosis.report` for the JSON and text)."""

    plant: Plant
    recording: Recording
    sigma: dict[str, float]
    sigma_spectrum: dict[str, float]
    nominal: Fit
    final: Fit
    evidence: dict[str, Evidence]
    verdict: str
    ambiguous: list[tuple[str, str, float]]
    untested: dict[str, str]
    scores: list[dict]
    history: list[dict]
    location: dict
    facts: dict
    timings: dict[str, float]
    ctx_nominal: dict
    ctx_final: dict
    decimate: int
    alternatives: list = field(default_factory=list)
    explanation: str = ""
    proposal: object = None

    @property
    def effect_names(self) -> list[str]:
        return list(self.final.names)


STAGE_NAMES = ("checks", "noise floor", "nominal fit", "locate", "testability", "search", "backward pass",
               "ambiguity", "competitors", "experiment", "report")


class _Stage:
    """Wall time per workflow stage; a progress bar over the stages (``note`` says what the
    current stage is doing, e.g. which effect it fits)."""

    def __init__(self, bar=None):
        self.t = {}
        self._name, self._t0, self.bar = None, None, bar

    def __call__(self, name):
        now = time.perf_counter()
        if self._name is not None:
            self.t[self._name] = self.t.get(self._name, 0.0) + now - self._t0
        self._name, self._t0 = name, now
        if self.bar is not None and name:
            self.bar.set_description(f"diagnose: {name}")
            self.bar.set_postfix_str("")
            if name not in self.t:
                self.bar.update(1)

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(text)

    def close(self):
        self("")
        self.t.pop("", None)
        if self.bar is not None:
            self.bar.n = self.bar.total
            self.bar.close()


def _channel_noise(x: np.ndarray) -> float:
    s = rs.noise_floor_differences(x, order=3)
    return float(s) if s > 0 else max(float(np.std(np.diff(x))) / np.sqrt(2), 1e-12)


def noise_floor(plant: Plant, rec: Recording, nominal: np.ndarray | None = None) -> dict[str, float]:
    """Noise floor σ_c of each channel's residual [channel units].

    The white sensor noise of a recorded signal x is the MAD of its third differences
    (:func:`exo_opt.signals.residuals.noise_floor_differences`): smooth motion contributes only
    (2πf·dt)³ of its amplitude, kinks from backlash or sticking are outliers the MAD ignores.
    σ_c combines the channel's own noise with the noise of the plant's ``noisy_inputs``
    propagated through the nominal model (central differences of the exact simulation; at
    the free nominal parameters ``nominal``, default the model file's):
    σ_c² = σ_y,c² + mean_k Σ_i (∂ŷ_c,k/∂u_i,k)² σ_u,i².
    A plant that knows a channel's σ_y (``plant.channel_noise``, e.g. a channel its
    conditioning low-pass filtered, whose third differences no longer show the noise) gives it.
    """

    known = getattr(plant, "channel_noise", None) or {}
    out = {c: (known[c] if c in known else _channel_noise(rec[c])) ** 2 for c in plant.channels}
    for u in plant.noisy_inputs:
        su = _channel_noise(rec[u])
        h = max(1e-6, 1e-3 * su)
        plus, minus = (Recording({**rec.columns, u: rec[u] + d}, rec.source, rec.meta) for d in (h, -h))
        yp, ym = plant.simulate(plus, [], nominal=nominal), plant.simulate(minus, [], nominal=nominal)
        for c in plant.channels:
            out[c] += float(np.mean(((yp[c] - ym[c]) / (2 * h)) ** 2)) * su ** 2
    return {c: float(np.sqrt(v)) for c, v in out.items()}


def check_recording(plant: Plant, rec: Recording) -> float:
    """Missing channels, NaN/inf, non-uniform or non-increasing time → DataError; returns dt."""
    rec.require(plant.inputs + plant.channels, min_samples=8)
    return rec.check_uniform()


def _context(plant, rec, fit: Fit, dt: float) -> dict:
    pred = {c: rec[c] - fit.residuals[c] for c in plant.channels}
    return {"dt": dt, "signals": plant.signals(rec), "predictions": pred,
            "measured": {c: rec[c] for c in plant.channels}}


def _sig(plant, name, ctx, fit, sigma):
    return sg.signature(name, ctx, fit.residuals, sigma, plant.effect_channels(fx.create(name)))


def locate(plant: Plant, rec: Recording, fit: Fit, sigma: dict, ctx: dict) -> dict:
    """Where the fit disagrees: per channel RMS/σ, whiteness, features, lag and binned residual."""
    out = {}
    dt = ctx["dt"]
    for c in plant.channels:
        e = fit.residuals[c]
        dec = max(1, len(e) // 5000)
        q, p = rs.ljung_box(e[::dec] / sigma[c], lags=20)
        feats = {f: sg.feature(f, ctx, fit.residuals, sigma, [c])
                 for f in ("channel_mean", "direction_step", "input_lag", "gain", "cubic", "position_trend")}
        centres, means, _ = rs.binned_mean(np.arange(len(e)) * dt, e / sigma[c], bins=10)
        out[c] = {"rms": float(np.sqrt(np.mean(e ** 2))), "rms_over_noise": float(np.sqrt(np.mean(e ** 2)) / sigma[c]),
                  "ljung_box_q": q, "ljung_box_p": p, "white": bool(p > 0.01),
                  "features_sigma": {k: v["amplitude"] for k, v in feats.items()},
                  "lag_s": feats["input_lag"]["lag_s"],
                  "vs_time_sigma": [float(m) for m in means]}
    return out


def _at_floor(fit: Fit, sigma: dict, ratio: float) -> bool:
    return all(v <= ratio * sigma[c] for c, v in fit.rms().items())


class Workflow:
    """One diagnosis of one recording (build, then :meth:`run`)."""

    def __init__(self, plant: Plant, rec: Recording, candidates: list[str] | None = None,
                 settings: DiagnosisSettings | None = None, progress: bool = False, experiment=None):
        self.experiment = experiment  # exo_opt.diagnosis.experiment.ExperimentSpace (None: no proposal)
        self.plant = plant
        self.rec = rec
        self.settings = settings or DiagnosisSettings()
        self.candidates = plant.check_candidates(candidates) if candidates else plant.candidates
        self.progress = progress

    def __repr__(self):
        return (f"diagnosis of {self.plant.name} on {self.rec.source or 'a recording'} "
                f"({len(self.rec)} samples); candidates: {', '.join(self.candidates)}")

    # ----------------------------------------------------------------- evidence
    def _blocked_rows(self, n_full: int):
        """(training mask, test rows) over the full-rate samples: ``folds`` contiguous test
        blocks, each trained on the rest less a gap of a tenth of a block on both sides."""
        S = self.settings
        out = []
        for train, test in rs.blocked_splits(n_full, S.folds, mode="blocked", gap=max(1, n_full // (10 * S.folds))):
            mask = np.zeros(n_full, dtype=bool)
            mask[train] = True
            out.append((mask, test))
        return out

    def _heldout(self, base: Fit, new: Fit) -> tuple[float, int]:
        gains = []
        for train, test_full in self.splits:
            fb = base if base.n_params == 0 else self.fitter.fit(base.names, base.theta, train=train, evaluate=False)
            fn = self.fitter.fit(new.names, new.theta, train=train, evaluate=False)
            cb = self.fitter.heldout_chi2(fb.theta, base.names, test_full)
            cn = self.fitter.heldout_chi2(fn.theta, new.names, test_full)
            gains.append((cb - cn) / max(self.plant.residual_spacing, 1.0))  # in independent samples
        return float(np.sum(gains)), int(np.sum(np.array(gains) > 0))

    def _bootstrap(self, new: Fit, name: str) -> tuple[float, float]:
        S = self.settings
        n_full = len(self.rec)
        block = min(max(2, int(S.bootstrap_block_s / self.dt)), n_full)
        rng = np.random.default_rng(S.seed)
        keys = [k for k in new.theta if k.split(".", 1)[0] == name]
        off = {f"{name}.{p.name}": p.off for p in fx.effect_class(name).parameters}
        k0 = max(keys, key=lambda k: abs(new.theta[k] - off[k]) / max(new.se.get(k, np.inf), 1e-300))
        est = new.theta[k0] - off[k0]
        same, rel = [], []
        for idx in rs.moving_block_bootstrap(n_full, block, S.bootstrap, rng):
            mask = np.zeros(n_full, dtype=bool)
            mask[idx] = True  # the blocks drawn (a time span drawn twice counts once)
            fb = self.fitter.fit(new.names, new.theta, train=mask, evaluate=False)
            d = fb.theta[k0] - off[k0]
            same.append(np.sign(d) == np.sign(est) and abs(d) > 0.1 * abs(est))
            rel.append(abs(d - est) / max(abs(est), 1e-300))
        return float(np.mean(same)), float(np.median(rel))

    def evidence(self, base: Fit, new: Fit, name: str, score: float) -> Evidence:
        S = self.settings
        n_eff = min(base.n_eff, new.n_eff)
        dbic = new.bic(n_eff) - base.bic(n_eff)
        cls = fx.effect_class(name)
        excl, plaus = False, True
        bounds = {d.name: (d.lower, d.upper) for d in self.plant.parameter_defaults([fx.create(name)])}
        for p in cls.parameters:
            k = f"{name}.{p.name}"
            lo, hi = new.intervals.get(k, (-np.inf, np.inf))
            if not (lo <= p.off <= hi):
                excl = True
            v, (lb, ub) = new.theta[k], bounds[k]
            span = ub - lb
            for b in (lb, ub):  # pinned to a limit of what the model represents (a bound that is not "off")
                if abs(v - b) < 1e-3 * span and abs(b - p.off) > 1e-3 * span:
                    plaus = False
        ev = Evidence(dbic, np.nan, 0, S.folds, excl, plaus, np.nan, np.nan,
                      _sig(self.plant, name, self.ctx(base), base, self.sigma)["amplitude"],
                      _sig(self.plant, name, self.ctx(new), new, self.sigma)["amplitude"], score)
        if dbic > -S.bic_margin:
            ev.failed.append("information criterion")
        if not excl:
            ev.failed.append("interval includes off")
        if not plaus:
            ev.failed.append("not plausible (at a bound)")
        if ev.failed:
            return ev
        ev.heldout_gain, ev.folds_improved = self._heldout(base, new)
        if ev.heldout_gain < S.heldout_margin or 2 * ev.folds_improved < S.folds:
            ev.failed.append("held-out error")
            return ev
        ev.bootstrap_same_side, ev.bootstrap_spread = self._bootstrap(new, name)
        if ev.bootstrap_same_side < 0.75:
            ev.failed.append("bootstrap unstable")
        if not (ev.signature_after <= S.signature_gone or ev.signature_after <= S.signature_drop * ev.signature_before):
            ev.failed.append("signature remains")
        ev.accepted = not ev.failed
        return ev

    def ctx(self, fit: Fit) -> dict:
        key = id(fit)
        if key not in self._ctx:
            self._ctx[key] = (fit, _context(self.plant, self.rec, fit, self.dt))
        return self._ctx[key][1]

    # --------------------------------------------------------------------- run
    def run(self) -> Diagnosis:
        """The workflow (module docstring), with BLAS on one thread
        (:func:`~exo_opt.executor.small_blas`: its products are a few columns long)."""
        from exo_opt.executor import small_blas

        with small_blas():
            return self._run()

    def _run(self) -> Diagnosis:
        S = self.settings
        bar = None
        if self.progress:
            from exo_opt.output import progress_bar

            bar = progress_bar(total=len(STAGE_NAMES), unit="stage")
        stage = _Stage(bar)
        stage("checks")
        self.dt = check_recording(self.plant, self.rec)
        self._ctx = {}
        stage("noise floor")
        self.sigma = noise_floor(self.plant, self.rec)
        stage("nominal fit")
        self.fitter = Fitter(self.plant, self.rec, self.sigma, S.fit, universe=self.candidates)
        nominal = self.fitter.fit([])
        if self.plant.noisy_inputs and self.plant.nominal_defaults():
            # input noise propagates through the identified geometry, not the model file's
            sigma = noise_floor(self.plant, self.rec, nominal.nominal_vector(self.plant))
            if any(abs(sigma[c] / self.sigma[c] - 1) > 0.02 for c in sigma):
                self.sigma = sigma
                self.fitter = self.fitter.with_sigma(sigma)
                nominal = self.fitter.fit([], nominal.theta)
        sig_hp = {}
        for c in self.plant.channels:
            try:
                sig_hp[c] = rs.noise_floor_highpass(nominal.residuals[c], self.dt, f_cut=0.25 / self.dt * 0.5)
            except ValueError:
                sig_hp[c] = float("nan")
        stage("locate")
        ctx0 = self.ctx(nominal)
        location = locate(self.plant, self.rec, nominal, self.sigma, ctx0)
        signals = ctx0["signals"]
        facts = sg.excitation_facts(signals, self.dt, len(self.rec))
        stage("testability")
        untested = {}
        for name in self.candidates:
            sens = self._sensitivity(nominal, name)
            why = sg.untestable_reason(name, facts, sens, S.testable_chi2, S.min_samples)
            if why:
                untested[name] = why
        testable = [c for c in self.candidates if c not in untested]
        if len(self.rec) >= S.min_samples:
            self.splits = self._blocked_rows(len(self.rec))
        current, evidence, history, scores_out = nominal, {}, [], []
        stage("search")
        pool, close = [], []
        self._known = {}
        while testable and len(current.names) < S.max_effects and len(self.rec) >= S.min_samples:
            # a residual at the noise floor in RMS can still hold structure (a mean shift, a
            # direction-dependent step): the score tests below look for it before the search stops
            at_floor = _at_floor(current, self.sigma, S.floor_ratio)
            # every testable candidate is scored at the current model (one masked by another
            # effect at the nominal model shows once that effect is in)
            scored = sorted(((*self.fitter.score(current, c), c) for c in testable if c not in current.names),
                            reverse=True)
            if not scored:
                break
            scores_out.append({"model": list(current.names), "screen": not current.names,
                               "scores": [{"effect": c, "lm": lm, "dof": d, "p": float(stats.chi2.sf(lm, d))}
                                          for lm, d, c in scored]})
            significant = [(lm, c) for lm, d, c in scored if stats.chi2.sf(lm, d) < S.score_alpha]
            history.append({"step": "screen", "model": list(current.names), "significant": [c for _, c in significant]})
            pool.extend(c for _, c in significant if c not in pool)
            if not significant:
                history.append({"step": "stop", "reason": "residual at the noise floor and no structure left in it "
                                "(no significant score)" if at_floor else "no candidate has a significant score"})
                break
            fits = []
            for lm, c in significant[: S.fit_top]:
                stage.note(f"fitting {' + '.join(current.names + [c])}")
                f = self.fitter.fit(current.names + [c], current.theta, also_from=[c])
                self._remember(f)
                fits.append((self._delta_bic(current, f), c, f, lm))
            fits.sort(key=lambda x: x[0])
            accepted = None
            for dbic, c, f, lm in fits:
                ev = self.evidence(current, f, c, lm)
                # every other significant candidate was fitted too: say which it beats by the margin
                rivals = {o: float(d - dbic) for d, o, _, _ in fits if o != c}
                history.append({"step": "try", "effect": c, "model": list(current.names), "accepted": ev.accepted,
                                "failed": list(ev.failed), "delta_bic": float(dbic),
                                "competitors_delta_bic": rivals,
                                "within_margin": [o for o, v in rivals.items() if abs(v) <= S.ambiguity_margin]})
                if ev.accepted:
                    accepted = (f, {c: ev})
                    close.extend(o for o, v in rivals.items() if v <= 10 * S.bic_margin and o not in close)
                    break
            if accepted is None:
                partners = self._masked_partners(current, significant, fits, testable, history)
                if len(significant) >= 2 or partners:
                    stage.note("fitting pairs")
                    accepted = self._try_pair(current, significant, {c: f for _, c, f, _ in fits}, history,
                                              partners)
            if accepted is None:
                history.append({"step": "stop", "reason": "no candidate passed the evidence tests"})
                break
            current, evs = accepted
            evidence.update(evs)
            stage("backward pass")
            current = self._backward(current, list(evs), evidence, history)
            stage("search")
        stage("ambiguity")
        current, _ = self._ambiguity(current, testable, evidence, history)
        stage("competitors")
        current, alternatives, ambiguous, explanation = self._competitors(current, close, testable, evidence,
                                                                           history, stage)
        stage("experiment")
        proposal = None
        if len(alternatives) >= 2 and self.experiment is not None:
            from exo_opt.diagnosis.experiment import propose

            stage.note("separating the alternatives")
            proposal = propose(self.plant, self.rec, [a.fit for a in alternatives], self.sigma, self.experiment,
                               S.bic_margin, self.settings.fit)
        stage("report")
        final_at = all(v <= S.explained_ratio * self.sigma[c] for c, v in current.rms().items())
        verdict = "ambiguous" if len(alternatives) >= 2 else ("explained" if final_at else "unexplained")
        ctx1 = self.ctx(current)
        stage.close()
        timings = dict(stage.t)
        timings.update({"setup_s": self.fitter.setup_time, "ipopt_s": self.fitter.solve_time,
                        "solves": self.fitter.n_solves, "models_set_up": self.fitter.n_setups,
                        "simulations": self.fitter.n_simulations})
        return Diagnosis(self.plant, self.rec, self.sigma, sig_hp, nominal, current, evidence, verdict, ambiguous,
                         untested, scores_out, history, location, facts, timings, ctx0, ctx1, self.fitter.decimate,
                         alternatives, explanation, proposal)

    def _remember(self, f: Fit) -> None:
        key = tuple(canonical(f.names))
        if f.residuals and (key not in self._known or f.chi2 < self._known[key].chi2):
            self._known[key] = f

    def _competitors(self, current: Fit, close: list[str], testable: list[str], evidence: dict, history: list,
                     stage) -> tuple:
        """Fit the competitors of the accepted set (:mod:`exo_opt.diagnosis.competitors`);
        returns (final fit, equal alternatives, ambiguous pairs, one-sentence explanation).
        The final fit is the most parsimonious equal alternative."""
        from exo_opt.diagnosis import competitors as cp

        S = self.settings
        if not current.names or not all(v <= S.explained_ratio * self.sigma[c] for c, v in current.rms().items()):
            return current, [], [], ""
        # an alternative is set aside only on the strength of evidence that accepts an effect
        alts = cp.fit_competitors(self.plant, self.fitter, current, close, testable, self.sigma, S.bic_margin,
                                  S.explained_ratio, S.max_effects, known=self._known, note=stage.note,
                                  activity_chi2=S.testable_chi2)
        if alts[0].fit is not current:
            current = alts[0].fit  # refined on the full-rate exact simulation
        for a in alts[1:]:
            history.append({"step": "competitor", "effects": a.names, "equal": a.equal, "failed": list(a.failed),
                            "separation_chi2": float(a.separation), "delta_loglik": float(a.delta_loglik)})
        equal = sorted([a for a in alts if a.equal], key=cp.parsimony_key)
        if len(equal) < 2:
            return current, [], [], ""
        chosen = equal[0]
        if chosen.fit is not current:
            for c in chosen.names:
                if c not in evidence:
                    base = self.fitter.fit([n for n in chosen.names if n != c], chosen.fit.theta)
                    evidence[c] = self.evidence(base, chosen.fit, c, float("nan"))
            for e in list(evidence):
                if e not in chosen.names:
                    evidence.pop(e)
            history.append({"step": "parsimony", "from": list(current.names), "to": chosen.names})
            current = chosen.fit
        pairs = []
        for a in equal[1:]:
            for e in current.names:
                if e in a.names:
                    continue
                for c in a.names:
                    if c not in current.names:
                        pairs.append((e, c, float(a.delta_bic - chosen.delta_bic)))
        return current, equal, pairs, cp.explanation(equal, len(self.rec))

    @staticmethod
    def _delta_bic(base: Fit, new: Fit) -> float:
        ne = min(base.n_eff, new.n_eff)
        return new.bic(ne) - base.bic(ne)

    def _masked_partners(self, current: Fit, significant: list, fits: list, testable: list[str],
                         history: list) -> list[tuple[float, str, str]]:
        """Candidates masked at the current model by a significant one that failed alone: for
        each of the top ``pair_top`` significant candidates c (its fit c added, not accepted),
        every other testable candidate o is scored at that fit; o is c's partner when its
        score is significant there (p < ``score_alpha``). Two effects that partly cancel (a
        series compliance softens, a stiffening spring stiffens) show this way: the second
        has no score at the current model, and a large one once the first is in. Returns
        [(LM of o at c's fit, c, o)]."""
        S = self.settings
        sig = {c for _, c in significant}
        out = []
        for dbic, c, f, _ in sorted(fits, key=lambda x: -x[3])[: S.pair_top]:
            for o in testable:
                if o in sig or o in f.names:
                    continue
                lm, dof = self.fitter.score(f, o)
                if stats.chi2.sf(lm, dof) < S.score_alpha:
                    out.append((float(lm), c, o))
        if out:
            history.append({"step": "masked partners", "model": list(current.names),
                            "partners": [{"with": c, "effect": o, "lm": lm} for lm, c, o in out]})
        return out

    def _try_pair(self, current: Fit, significant: list, singles: dict, history: list, partners=()):
        """Two effects added together, when neither passes alone (e.g. a compliance and a
        stiffening spring that partly cancel): the pairs of the top ``pair_top`` significant
        candidates, and each of them with its masked partners (:meth:`_masked_partners`:
        significant once it is in), are fitted; the best by BIC must pass the evidence tests
        for each member against the pair without it."""
        S = self.settings
        names = [c for _, c in significant[: S.pair_top]]
        lms = {c: lm for lm, c in significant}
        combos = list(itertools.combinations(names, 2))
        for lm, c, o in partners:
            lms.setdefault(o, lm)
            if (c, o) not in combos and (o, c) not in combos:
                combos.append((c, o))
        pairs = []
        for a, b in combos:
            f = self.fitter.fit(current.names + [a, b], current.theta, also_from=[a, b])
            self._remember(f)
            pairs.append((self._delta_bic(current, f), a, b, f))
        pairs.sort(key=lambda x: x[0])
        for dbic, a, b, f in pairs[:1]:
            evs = {}
            for e, other in ((a, b), (b, a)):
                base = self.fitter.fit(current.names + [other], f.theta)
                if other in singles and singles[other].chi2 < base.chi2:
                    base = singles[other]
                evs[e] = self.evidence(base, f, e, lms[e])
            ok = all(ev.accepted for ev in evs.values())
            history.append({"step": "try pair", "effects": [a, b], "model": list(current.names), "accepted": ok,
                            "failed": {e: list(ev.failed) for e, ev in evs.items()}, "delta_bic": float(dbic)})
            if ok:
                return f, evs
        return None

    def _sensitivity(self, base: Fit, name: str) -> float:
        """χ² change a large instance of ``name`` would cause, Σ((ŷ_on − ŷ)/σ)², after the
        plant's free nominal parameters absorb what they can (the change is projected off
        their Jacobian on the fitting copy and scaled to the whole recording)."""
        cls = fx.effect_class(name)
        eff = cls(**{p.name: p.large for p in cls.parameters})
        sim_on = self.fitter.simulate(base.effects() + [eff], base.nominal_vector(self.plant))
        chans = self.plant.channels
        delta = {c: (sim_on[c] - (self.rec[c] - base.residuals[c])) / self.sigma[c] for c in chans}
        per = max(self.plant.residual_spacing, 1.0)  # χ² in independent samples
        if not self.plant.nominal_defaults():
            return float(sum(np.sum(v ** 2) for v in delta.values())) / per
        f = self.fitter
        cp = f.copy(base.names, f.window(base.names, base.theta))
        d = np.concatenate([cp.weights * delta[c][cp.rows] for c in chans])
        names = f.active(base.names)
        th = np.array([base.theta[k] for k in names])
        J = f._weighted_jacobian(base.names, th)[:, :len(self.plant.nominal_defaults())]
        d = d - J @ np.linalg.lstsq(J, d, rcond=None)[0]
        return float(d @ d) * len(self.rec) / cp.n / per

    def _backward(self, current: Fit, newest: list[str], evidence: dict, history: list) -> Fit:
        S = self.settings
        for e in [n for n in current.names if n not in newest]:
            names = [n for n in current.names if n != e]
            # warm start from the current values, and a cold start (the removed effect may have
            # held the others in a corner of their space); keep the better fit
            reduced = min((self.fitter.fit(names, current.theta), self.fitter.fit(names, {})), key=lambda f: f.chi2)
            ne = min(reduced.n_eff, current.n_eff)
            rise = reduced.bic(ne) - current.bic(ne)
            history.append({"step": "remove?", "effect": e, "delta_bic": float(rise), "removed": bool(rise < S.bic_margin)})
            if rise < S.bic_margin:
                evidence.pop(e, None)
                current = reduced
        return current

    def _ambiguity(self, current: Fit, testable: list[str], evidence: dict,
                   history: list) -> tuple[Fit, list[tuple[str, str, float]]]:
        """Fit each accepted effect's confounders in its place. One that is better by more
        than ``ambiguity_margin`` and passes the evidence tests against the model without
        the effect replaces it (the score ranking only orders the first fits); one with no
        more parameters within the margin explains the data equally (ambiguous); a richer
        alternative that fits only as well is not preferred (parsimony)."""
        S = self.settings
        for _ in range(len(testable) + 1):
            out, swapped = [], False
            for e in current.names:
                cls = fx.effect_class(e)
                alts = [c for c in testable if c not in current.names and
                        (c in cls.confounders or e in fx.effect_class(c).confounders)]
                for c in alts:
                    names = [n for n in current.names if n != e] + [c]
                    start = {k: v for k, v in current.theta.items() if not k.startswith(e + ".")}
                    alt = self.fitter.fit(names, start, also_from=[c])
                    ne = min(alt.n_eff, current.n_eff)
                    d = alt.bic(ne) - current.bic(ne)
                    richer = len(fx.effect_class(c).parameters) > len(cls.parameters)
                    if d < -S.ambiguity_margin:
                        base = self.fitter.fit([n for n in current.names if n != e], start)
                        ev = self.evidence(base, alt, c, float("nan"))
                        history.append({"step": "swap?", "effect": e, "for": c, "delta_bic": float(d),
                                        "accepted": ev.accepted, "failed": list(ev.failed)})
                        if ev.accepted:
                            evidence.pop(e, None)
                            evidence[c] = ev
                            # the others were accepted next to e: each must still earn its place
                            current, swapped = self._backward(alt, [c], evidence, history), True
                            break
                    elif d < S.ambiguity_margin and not richer:
                        out.append((e, c, float(d)))
                if swapped:
                    break
            if not swapped:
                return current, out
        return current, out


def diagnose(plant: Plant, rec: Recording, candidates: list[str] | None = None,
             settings: DiagnosisSettings | None = None, progress: bool = False) -> Diagnosis:
    """Run the workflow (see module docstring) and return the :class:`Diagnosis`."""
    return Workflow(plant, rec, candidates, settings, progress).run()


__all__ = ["DiagnosisSettings", "Diagnosis", "Evidence", "Workflow", "diagnose", "noise_floor", "check_recording",
           "DataError", "canonical"]
