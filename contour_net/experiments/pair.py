"""A pair of feelers traced and measured offline (beyond the paper; contour_net.model.pair).

``trace_pairs`` runs heads of two antennae against section 3.3's objects (``random_pair_scene``:
one antenna starts beside the object as a single antenna does, the other at rest) in one
coordination mode, each antenna until its SCAN_CONTACTS contacts or the step budget, in chunks
wherever contour_net.experiments.parallel says. ``pair_study`` compares, over the same scenes,
one antenna (the one that touches first, alone: what it does in ``independent`` mode, which a
test checks bit for bit) with the pair in every mode: the accuracy of the calibrated early
decision (``Recognizer``'s rule on the fused evidence, late fusion of the shipped model's
posteriors, and early fusion with a model trained on pair scans), the sim time it takes, the
contacts per antenna, and how often the shafts crossed.
"""
from __future__ import annotations

import numpy as np

from contour_net.experiments.parallel import capacity, run_tasks
from contour_net.model.pair import COORDINATION_MODES, HEAD_PAIR, PairCoordinator, PairParams
from contour_net.model.params import ContourNetParams
from contour_net.model.shapes import RECOGNITION_SHAPES
from contour_net.recognition.calibration import softmax
from contour_net.recognition.fusion import fit_fusion_weight, fuse_posteriors
from contour_net.recognition.live import Recognizer
from contour_net.recognition.scans import COMPONENT_NAMES, SCAN_CONTACTS, Dataset

# A pair's step budget: 60 s, three times one antenna's median decision time (docs/REPRODUCTION.md).
PAIR_STEP_BUDGET = 3000
PAIR_CHUNK = 50          # heads per task


def pair_scenes(per_shape: int, seed: int, shapes=None, second: str = 'aimed'):
    """(scenes, labels): ``per_shape`` pair scenes of every shape, each from its own stream
    (``second``: the other antenna starts aimed too, or at rest)."""
    from sim_bridge.pair_world import random_pair_scene
    shapes = tuple(shapes or RECOGNITION_SHAPES[3])
    rows = [(label, k) for label in range(len(shapes)) for k in range(per_shape)]
    return ([random_pair_scene(shapes[label], np.random.default_rng([seed, label, k, 2]), second=second)
             for label, k in rows], np.array([label for label, _ in rows]))


def trace_pair_chunk(scenes, params: ContourNetParams, pair: PairParams, steps: int, contacts: int) -> dict:
    """One task: trace ``scenes`` as heads of two antennae; per antenna row (2h + side) its first
    ``contacts`` contacts on the object (oscillator derivative, distance, step, point in its own
    frame). ``pair.shafts`` is the world's rule and what the CPGs know of it: with 'obstacles' a
    shaft stopped by its partner's is no sample (no point) and, told by the geometry
    (``partner_touches``, per antenna), no contact to the CPG; ``partner_contacts`` counts the
    world's (onsets, per head), ``partner_events`` any the CPGs took for the object (per antenna)."""
    from contour_net.experiments.tracing import run_closed_loop, start_controller
    from sim_bridge.pair_world import PairWorld
    starts = [scene.seen_by(side) for scene in scenes for side in (0, 1)]
    coordinator = PairCoordinator(pair, start_controller(params, starts))
    with PairWorld(scenes, params.dt, shafts=pair.shafts) as world:
        run = run_closed_loop(coordinator, world, steps, record_path=False, enough_events=contacts)
        crossings, min_clearance = world.crossings.copy(), world.min_clearance.copy()
        partner_contacts = world.partner_contacts.copy()
    n = 2 * len(scenes)
    out = {'samples': np.zeros((n, contacts, 3)), 'n_contacts': np.zeros(n, np.int64),
           'event_steps': np.full((n, contacts), -1, np.int64), 'points': np.zeros((n, contacts, 3)),
           'crossings': crossings, 'min_clearance': min_clearance, 'guarded_steps': coordinator.guarded_steps.copy(),
           'forwards': coordinator.phase_forwards.copy(), 'partner_contacts': partner_contacts,
           'partner_events': np.zeros(n, np.int64), 'partner_touches': coordinator.partner_touches.copy()}
    for row, columns in enumerate(run.events.per_antenna(n)):
        (event_steps, points, derivative, distance), out['partner_events'][row] = on_the_object(columns)
        k = min(len(event_steps), contacts)
        out['n_contacts'][row] = k
        out['samples'][row, :k, :2] = derivative[:k]
        out['samples'][row, :k, 2] = distance[:k]
        out['event_steps'][row, :k] = event_steps[:k]
        if k:
            out['points'][row, :k] = HEAD_PAIR[row % 2].own_frame(points[:k])
    return out


def on_the_object(columns) -> tuple:
    """An antenna's events (steps, points, derivatives, distances) without its partner touches, which
    have no point (shafts='obstacles'), and how many those were."""
    on_object = ~np.isnan(columns[1][:, 0])
    return tuple(column[on_object] for column in columns), int(np.count_nonzero(~on_object))


def trace_pairs(scenes, params: ContourNetParams, pair: PairParams, steps: int = PAIR_STEP_BUDGET,
                contacts: int = SCAN_CONTACTS, progress=None) -> dict:
    """``trace_pair_chunk`` over all ``scenes`` in tasks, merged (rows stay in scene order)."""
    size = max(1, min(PAIR_CHUNK, -(-len(scenes) // max(1, 2 * capacity()))))
    bounds = list(range(0, len(scenes), size)) + [len(scenes)]
    chunks = [scenes[lo:hi] for lo, hi in zip(bounds[:-1], bounds[1:])]
    parts = run_tasks(trace_pair_chunk, [(chunk, params, pair, steps, contacts) for chunk in chunks],
                      progress=progress, sizes=[len(c) for c in chunks])
    return {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}


def antenna_scans(traced: dict, labels, rows, class_names=RECOGNITION_SHAPES[3]) -> Dataset:
    """The scans of antenna ``rows`` (one per head) as single-antenna scans, in their own frames."""
    n = len(rows)
    return Dataset(traced['samples'][rows], traced['n_contacts'][rows], np.asarray(labels), tuple(class_names),
                   COMPONENT_NAMES[3], np.zeros(n, bool), np.ones(n), {'dims': 3, 'pair': True},
                   traced['event_steps'][rows], traced['points'][rows])


def pair_scans(traced: dict, labels, contacts: int = SCAN_CONTACTS, class_names=RECOGNITION_SHAPES[3]) -> Dataset:
    """Each head's contacts of both antennae in event order (left first at the same step), the
    first ``contacts`` of them, tagged with their antenna: the scans of early fusion."""
    heads = len(labels)
    out = Dataset(np.zeros((heads, contacts, 3)), np.zeros(heads, np.int64), np.asarray(labels), tuple(class_names),
                  COMPONENT_NAMES[3], np.zeros(heads, bool), np.ones(heads), {'dims': 3, 'pair': True},
                  np.full((heads, contacts), -1, np.int64), np.zeros((heads, contacts, 3)),
                  np.full((heads, contacts), -1, np.int64))
    for h in range(heads):
        merged = sorted((traced['event_steps'][2 * h + side, i], side, i) for side in (0, 1)
                        for i in range(traced['n_contacts'][2 * h + side]))[:contacts]
        for j, (step, side, i) in enumerate(merged):
            out.samples[h, j] = traced['samples'][2 * h + side, i]
            out.points[h, j] = traced['points'][2 * h + side, i]
            out.event_steps[h, j], out.antenna[h, j] = step, side
        out.n_contacts[h] = len(merged)
    return out


def _posteriors_by_count(model, scans: Dataset, contacts: int) -> np.ndarray:
    """(N, contacts + 1, C): the model's calibrated posterior after 0..contacts contacts (0: uniform)."""
    classes = len(model.class_names)
    by_count = [np.full((len(scans.labels), classes), 1.0 / classes)]
    by_count += [softmax(model.scores(scans.first_contacts(k)), model.temperature) for k in range(1, contacts + 1)]
    return np.stack(by_count, axis=1)


def _decide_along(event_steps, posteriors, totals, recognizer: Recognizer, labels, steps: int, dt: float) -> dict:
    """Where ``recognizer`` decides each head along its events: (H, E) step of each event (-1:
    none), the posterior after it (H, E, C), and the contacts counted by then (H, E)."""
    heads, events = event_steps.shape
    decided_at, allowed_at = np.full(heads, steps), np.full(heads, steps)
    guess = np.zeros(heads, dtype=np.int64)
    decided, allowed = np.zeros(heads, dtype=bool), np.zeros(heads, dtype=bool)
    for e in range(events):
        real = event_steps[:, e] >= 0
        counted = np.minimum(totals[:, e], recognizer.contacts)
        confidence = posteriors[:, e].max(axis=1)
        now = real & ~decided & recognizer.decides(counted, confidence)
        decided_at[now] = event_steps[now, e]
        guess[now] = posteriors[now, e].argmax(axis=1)
        decided |= now
        last = real & ~decided
        guess[last] = posteriors[last, e].argmax(axis=1)        # undecided: the last guess, at the budget's end
        first_allowed = real & ~allowed & recognizer.decides(counted, np.ones(heads))
        allowed_at[first_allowed] = event_steps[first_allowed, e]
        allowed |= first_allowed
    times = decided_at * dt
    # the earliest the rule lets a head decide: the event that brings its count to min_contacts,
    # however sure the model is. No mode can decide before it, so it bounds what coordination buys.
    return {'accuracy': float(np.mean(guess == labels)), 'median_decision_s': float(np.median(times)),
            'p90_decision_s': float(np.quantile(times, 0.9)), 'decided_share': float(decided.mean()),
            'median_earliest_s': float(np.median(allowed_at * dt)),
            'decision_s': times, 'correct': guess == labels}


def _merged_events(traced, first_rows, other_rows, post_first, post_other):
    """Per head, along the merged events of both antennae: (H, E) step (-1: none), each antenna's
    posterior by then ((H, E, C) twice), its contacts by then ((H, E) twice), and their total."""
    heads = len(first_rows)
    n_first, n_other = traced['n_contacts'][first_rows], traced['n_contacts'][other_rows]
    width = int((n_first + n_other).max()) if heads else 0
    steps = np.full((heads, width), -1, np.int64)
    counts = np.zeros((2, heads, width), np.int64)
    for h in range(heads):
        merged = sorted([(traced['event_steps'][first_rows[h], i], 0) for i in range(n_first[h])]
                        + [(traced['event_steps'][other_rows[h], i], 1) for i in range(n_other[h])])
        for e, (step, side) in enumerate(merged):
            steps[h, e] = step
            counts[side, h, e:] += 1
    parts = [np.take_along_axis(post, np.minimum(count, post.shape[1] - 1)[:, :, None], axis=1)
             for post, count in zip((post_first, post_other), counts)]
    return steps, parts, counts, counts.sum(axis=0)


def _late_fusion(traced, first_rows, other_rows, post_first, post_other, weight: float):
    """(steps (H, E), fused posterior (H, E, C), total contacts (H, E)) along the merged events."""
    steps, parts, counts, totals = _merged_events(traced, first_rows, other_rows, post_first, post_other)
    heads, width, classes = parts[0].shape
    fused = fuse_posteriors([part.reshape(-1, classes) for part in parts], [count.ravel() for count in counts],
                            weight=weight).reshape(heads, width, classes)
    return steps, fused, totals


def fusion_weight(traced, labels, model, recognizer: Recognizer) -> float:
    """Late fusion's weight for pairs traced like ``traced`` (calibration pairs, never the test
    ones) and recognised by ``model``: fitted on every moment at which ``recognizer``'s rule may
    decide (from its min_contacts on; only its counts are used)."""
    heads = len(labels)
    first = 2 * np.arange(heads) + np.asarray(traced['first'], dtype=np.int64)
    other = first ^ 1
    posteriors = [_posteriors_by_count(model, antenna_scans(traced, labels, rows), recognizer.contacts)
                  for rows in (first, other)]
    steps, parts, counts, totals = _merged_events(traced, first, other, *posteriors)
    moments = (steps >= 0) & (totals >= recognizer.min_contacts)
    return fit_fusion_weight([part[moments] for part in parts], [count[moments] for count in counts],
                             np.broadcast_to(np.asarray(labels)[:, None], steps.shape)[moments])


def mode_summary(traced, labels, model, recognizer: Recognizer, steps: int, dt: float, single: bool = False,
                 weight: float = 1.0):
    """(row, decisions) of one mode (late fusion with ``model`` and fusion ``weight``), or, with
    ``single``, of the antenna that touched first, alone."""
    heads = len(labels)
    first = 2 * np.arange(heads) + np.asarray(traced['first'], dtype=np.int64)
    other = first ^ 1
    contacts = recognizer.contacts
    post_first = _posteriors_by_count(model, antenna_scans(traced, labels, first), contacts)
    if single:
        event_steps = traced['event_steps'][first]
        totals = np.tile(np.arange(1, event_steps.shape[1] + 1), (heads, 1))
        decision = _decide_along(event_steps, post_first[:, 1:], totals, recognizer, labels, steps, dt)
        row = {'contacts_per_antenna': [float(traced['n_contacts'][first].mean())]}
    else:
        post_other = _posteriors_by_count(model, antenna_scans(traced, labels, other), contacts)
        merged_steps, fused, totals = _late_fusion(traced, first, other, post_first, post_other, weight)
        decision = _decide_along(merged_steps, fused, totals, recognizer, labels, steps, dt)
        row = {'fusion_weight': weight, 'contacts_per_antenna': [float(traced['n_contacts'][first].mean()),
                                        float(traced['n_contacts'][other].mean())],
               'crossings': int(traced['crossings'].sum()), 'heads_crossed': int((traced['crossings'] > 0).sum()),
               'min_clearance': float(traced['min_clearance'].min()),
               'second_reached': float(np.mean(traced['n_contacts'][other] > 0)),
               'guarded_share': float(traced['guarded_steps'].sum() / (heads * steps)),
               'partner_contacts': int(traced['partner_contacts'].sum()),
               'heads_with_partner_contacts': int((traced['partner_contacts'] > 0).sum()),
               'partner_events_per_antenna': float(traced['partner_events'].mean()),
               'partner_touches_per_antenna': float(traced['partner_touches'].mean())}
    return {**{k: v for k, v in decision.items() if k not in ('decision_s', 'correct')}, **row}, decision


def accuracy_over_time(decision: dict, grid) -> list:
    """Share of heads decided and right by each sim time of ``grid``."""
    return [float(np.mean(decision['correct'] & (decision['decision_s'] <= t))) for t in grid]


def pair_study(scenes, labels, params: ContourNetParams, recognizer: Recognizer, late_models: dict,
               early_models: dict | None = None, modes=COORDINATION_MODES, steps: int = PAIR_STEP_BUDGET,
               progress=None, fusion_weights: dict | None = None, shafts: str = 'pass_through') -> dict:
    """The table of issue 24: one antenna and the pair in each mode over the same scenes.

    late_models: {'single' or mode: a single-antenna model}: the one antenna alone is recognised by
    ``late_models['single']`` (the shipped model), each mode's late fusion by its own entry (a model
    trained on the antenna scans of that mode's pairs; the single one where absent). early_models:
    {mode: a model on pair scans (PairFeatures)}, rows ``early_fusion_<mode>``. fusion_weights:
    {mode: late fusion's weight (``fusion_weight`` on calibration pairs)}; 1 where absent. shafts:
    the pair world's rule ('obstacles': shafts that stop each other, a real head's; the one antenna
    alone is the same either way)."""
    result = {'experiment': 'pair', 'heads': len(labels), 'step_budget': steps, 'dt': params.dt, 'shafts': shafts,
              'threshold': recognizer.confidence_threshold, 'min_contacts': recognizer.min_contacts, 'modes': {}}
    curves, grid = {}, np.linspace(0.0, steps * params.dt, 121)
    firsts = np.array([scene.first for scene in scenes])

    def add(name, row, decision):
        result['modes'][name], curves[name] = row, accuracy_over_time(decision, grid)

    for mode in modes:
        traced = trace_pairs(scenes, params, PairParams(coordination=mode, shafts=shafts), steps, recognizer.contacts,
                             progress)
        traced['first'] = firsts
        if mode == 'independent':
            # one antenna alone: the first to touch, as it runs in independent mode with no partner's
            # shaft in its way (the pass-through world's trace; on a physical head it is blocked)
            alone = traced if shafts == 'pass_through' else {
                **trace_pairs(scenes, params, PairParams(coordination=mode), steps, recognizer.contacts, progress),
                'first': firsts}
            add('single', *_one_antenna(mode_summary(alone, labels, late_models['single'], Recognizer(
                late_models['single'], recognizer.contacts, recognizer.confidence_threshold, recognizer.min_contacts),
                steps, params.dt, single=True)))
        model = late_models.get(mode, late_models['single'])
        row, decision = mode_summary(traced, labels, model, _rule(recognizer, model), steps, params.dt,
                                     weight=(fusion_weights or {}).get(mode, 1.0))
        add(mode, row, decision)
        if early_models and mode in early_models:
            fused_model = early_models[mode]
            scans = pair_scans(traced, labels, recognizer.contacts)
            posteriors = _posteriors_by_count(fused_model, scans, recognizer.contacts)[:, 1:]
            totals = np.tile(np.arange(1, recognizer.contacts + 1), (len(labels), 1))
            decision = _decide_along(scans.event_steps, posteriors, totals, _rule(recognizer, fused_model), labels,
                                     steps, params.dt)
            add(f'early_fusion_{mode}', {**{k: v for k, v in decision.items() if k not in ('decision_s', 'correct')},
                                         'crossings': row['crossings'], 'partner_contacts': row['partner_contacts']},
                decision)
    single = result['modes']['single']['median_decision_s']
    for row in result['modes'].values():
        row['median_vs_single'] = row['median_decision_s'] / single if single else None
    result['curves'] = {'time_s': grid.tolist(), **curves}
    return result


def _one_antenna(summary):
    row, decision = summary
    return {**row, 'crossings': 0}, decision            # one antenna has no other to cross


def _rule(recognizer: Recognizer, model) -> Recognizer:
    return Recognizer(model, recognizer.contacts, recognizer.confidence_threshold, recognizer.min_contacts)


def pair_antenna_scans(traced: dict, labels) -> 'Dataset':
    """Both antennae's scans of traced pairs as single-antenna scans (late fusion's training data:
    a right antenna is a mirrored left, so one model learns both)."""
    from contour_net.recognition.scans import concatenate
    rows = np.arange(len(labels))
    return concatenate([antenna_scans(traced, labels, 2 * rows + side) for side in (0, 1)])


def trace_training_pairs(per_shape: int, seed: int, params: ContourNetParams, mode: str,
                         contacts: int = SCAN_CONTACTS, steps: int = PAIR_STEP_BUDGET, progress=None,
                         second: str = 'aimed', shafts: str = 'pass_through') -> tuple[dict, np.ndarray]:
    """(traced, labels): fresh pair scenes of ``seed`` traced in ``mode`` (training or calibration pairs)."""
    scenes, labels = pair_scenes(per_shape, seed, second=second)
    traced = trace_pairs(scenes, params, PairParams(coordination=mode, shafts=shafts), steps, contacts, progress)
    traced['first'] = np.array([scene.first for scene in scenes])
    traced['meta'] = {'per_shape': per_shape, 'seed': seed, 'coordination': mode, 'params': params.as_dict(),
                      'contacts': contacts, 'step_budget': steps, 'shafts': shafts}
    return traced, labels


def pair_training_scans(traced: dict, labels):
    """(pair scans, antenna scans) of ``trace_training_pairs``'s pairs: early fusion's and late
    fusion's training data."""
    pairs = pair_scans(traced, labels, traced['meta']['contacts'])
    antennae = pair_antenna_scans(traced, labels)
    pairs.meta.update(traced['meta'])
    antennae.meta.update(traced['meta'])
    return pairs, antennae


def trace_pair(shape: str, params: ContourNetParams, pair: PairParams, seed: int = 0, steps: int | None = None,
               png=None) -> dict:
    """One head of two antennae against one object (`contour-net trace --dims 3 --pair`): its
    summary (contacts per antenna on the object, crossings, partner contacts and the CPGs' told
    partner touches, smallest shaft distance) and, with ``png``, its figure. ``pair.shafts``:
    the world's rule, and what the CPGs know of it."""
    import time

    from contour_net.experiments.tracing import TRACE_STEPS, run_closed_loop, start_controller
    from contour_net.model.pair import SIDES
    from contour_net.model.shapes import WORLD_SHAPES
    from sim_bridge.pair_world import PairWorld, random_pair_scene
    if shape not in WORLD_SHAPES[3]:
        raise ValueError(f'3D shapes are {", ".join(WORLD_SHAPES[3])}; got {shape!r}')
    steps = steps or TRACE_STEPS
    scene = random_pair_scene(shape, np.random.default_rng(seed))
    t0 = time.perf_counter()
    coordinator = PairCoordinator(pair, start_controller(params, [scene.seen_by(side) for side in (0, 1)]))
    with PairWorld([scene], params.dt, shafts=pair.shafts) as world:
        run = run_closed_loop(coordinator, world, steps)
        crossings, clearance = int(world.crossings[0]), float(world.min_clearance[0])
        partner_contacts = int(world.partner_contacts[0])
    events = [on_the_object(run.events.for_antenna(side))[0] for side in (0, 1)]
    summary = {'dims': 3, 'pair': True, 'shape': shape, 'seed': seed, 'scale': scene.scale,
               'position': list(scene.position), 'coordination': pair.coordination, 'steps': run.steps,
               'sim_time_s': run.steps * params.dt, 'antennas': list(SIDES),
               'contacts': [len(columns[0]) for columns in events], 'shafts': pair.shafts,
               'partner_contacts': partner_contacts, 'partner_touches': [int(t) for t in coordinator.partner_touches],
               'phase_forwards': [int(f) for f in coordinator.phase_forwards],
               'crossings': crossings, 'min_clearance': clearance, 'wall_s': time.perf_counter() - t0}
    if png:
        from contour_net.experiments.plotting import plot_pair_scan
        title = (f'{shape}, scale {scene.scale:.2f}, seed {seed}, {pair.coordination}: contacts '
                 f'{summary["contacts"][0]} + {summary["contacts"][1]}, {crossings} crossings')
        summary['png'] = plot_pair_scan(png, scene, [run.path[:, side] for side in (0, 1)],
                                        [e[1] for e in events], [e[3] for e in events], title)
    return summary
