"""Figures like the paper's, written as PNG (matplotlib, headless Agg backend)."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path) -> str:
    path = os.fspath(path)
    directory = os.path.dirname(path)
    if directory:
        os.makedirs(directory, exist_ok=True)
    tmp = path + '.part'
    fig.savefig(tmp, dpi=120, bbox_inches='tight', format='png')
    plt.close(fig)
    os.replace(tmp, path)  # a finished file or none, never half a PNG
    return path


def plot_planar_trace(path, contours, tip_path, contact_points, title=''):
    """Figure 2B: the shape in black, the tip's path in blue, contacts as red dots."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for contour in contours:
        pts = np.asarray(contour.points)
        if contour.closed:
            pts = np.vstack([pts, pts[:1]])
            ax.fill(pts[:, 0], pts[:, 1], color='0.85', zorder=1)
        ax.plot(pts[:, 0], pts[:, 1], color='black', lw=2, zorder=2)
    tip_path = np.asarray(tip_path)
    ax.plot(tip_path[:, 0], tip_path[:, 1], color='tab:blue', lw=0.8, zorder=3, label='tip path')
    cp = np.asarray(contact_points).reshape(-1, 2)
    if len(cp):
        ax.plot(cp[:, 0], cp[:, 1], 'o', color='red', ms=3.5, zorder=4, label='contacts')
    ax.set_aspect('equal')
    ax.set_title(title, fontsize=9)
    ax.legend(loc='upper right', fontsize=7)
    return _save(fig, path)


def plot_success_rate(path, levels, success_rate, trials, budget_steps):
    """Figure 3B: success rate of scanning the rough surface against the noise level r."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(levels, 100 * np.asarray(success_rate), width=0.4, color='tab:blue')
    ax.set_xlabel('noise level r')
    ax.set_ylabel('success rate [%]')
    ax.set_ylim(0, 105)
    ax.set_title(f'rough-surface scans, N = {trials} per level, budget {budget_steps} steps',
                 fontsize=9)
    ax.grid(axis='y', alpha=0.3)
    return _save(fig, path)


def plot_antenna_trace(path, vertices, triangles, head, tip_path, contact_points, depth_path=None,
                       antenna_end=None, title=''):
    """Figure 4: the object in grey, the head (green) with its antenna, the antenna's path in
    blue, contacts as red dots.

    The antenna reaches past the object, so its tip's path lies behind it; ``depth_path``
    (the antenna point at the mean contact distance) shows the scan on the object instead.
    """
    fig, ax, faces = _object_figure(vertices, triangles)
    trace = np.asarray(depth_path if depth_path is not None else tip_path)
    ax.plot(trace[:, 0], trace[:, 1], trace[:, 2], color='tab:blue', lw=0.7,
            label='antenna path at contact depth' if depth_path is not None else 'tip path')
    cp = np.asarray(contact_points).reshape(-1, 3)
    if len(cp):
        ax.scatter(cp[:, 0], cp[:, 1], cp[:, 2], color='red', s=9, depthshade=False, label='contacts')
    ax.scatter(*np.asarray(head), color='green', s=80, label='head')
    if antenna_end is not None:
        seg = np.stack([head, antenna_end])
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color='green', lw=1.5)
    return _finish_object_figure(fig, ax, np.vstack([faces.reshape(-1, 3), trace]), title, path)


def _object_figure(vertices, triangles):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection='3d')
    faces = np.asarray(vertices)[np.asarray(triangles)]
    ax.add_collection3d(Poly3DCollection(faces, facecolor='0.75', edgecolor='0.55', linewidth=0.2,
                                         alpha=0.45))
    return fig, ax, faces


def _finish_object_figure(fig, ax, pts, title, path):
    centre = pts.mean(axis=0)
    span = (pts.max(axis=0) - pts.min(axis=0)).max() / 2 * 1.1
    ax.set_xlim(centre[0] - span, centre[0] + span)
    ax.set_ylim(centre[1] - span, centre[1] + span)
    ax.set_zlim(centre[2] - span, centre[2] + span)
    ax.view_init(elev=12, azim=200)   # looking back at the object from beside the head
    ax.set_xlabel('x')
    ax.set_ylabel('y')
    ax.set_zlabel('z')
    ax.set_title(title, fontsize=9)
    ax.legend(loc='upper left', fontsize=7)
    return _save(fig, path)


def plot_pair_scan(path, scene, joint_paths, contact_points, distances, title=''):
    """Figure 4 for a head of two antennae (contour_net.model.pair): each antenna's path at its
    mean contact depth from its base, its contacts, and its last pose, the left in blue, the
    right in orange. joint_paths, contact_points (head frame), distances: one per antenna."""
    from contour_net.model.pair import HEAD_PAIR, SIDES
    vertices, triangles = scene.mesh()
    fig, ax, faces = _object_figure(vertices, triangles)
    drawn = [faces.reshape(-1, 3)]
    for side, (joints, points, distance, colour, dot) in enumerate(zip(
            joint_paths, contact_points, distances, ('tab:blue', 'tab:orange'), ('red', 'purple'))):
        mount = HEAD_PAIR[side]
        model = mount.antenna()
        directions = model.direction(np.asarray(joints, float).reshape(-1, 2))
        depth = float(np.mean(distance)) if len(distance) else model.length
        trace = np.asarray(mount.base) + depth * directions
        ax.plot(trace[:, 0], trace[:, 1], trace[:, 2], color=colour, lw=0.7,
                label=f'{SIDES[side]} antenna at contact depth')
        cp = np.asarray(points).reshape(-1, 3)
        if len(cp):
            ax.scatter(cp[:, 0], cp[:, 1], cp[:, 2], color=dot, s=9, depthshade=False, label=f'{SIDES[side]} contacts')
        seg = np.stack([mount.base, trace[-1]])
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color='green', lw=1.5)
        drawn.append(trace)
    bases = np.array([m.base for m in HEAD_PAIR])
    ax.scatter(bases[:, 0], bases[:, 1], bases[:, 2], color='green', s=60, label='antenna bases')
    return _finish_object_figure(fig, ax, np.vstack(drawn), title, path)


def plot_antenna_scan(path, scene, joint_path, contact_points, distances, title=''):
    """Figure 4 for a 3D scene from what the antenna senses: the joint-angle path, the contact
    points and distances (the offline trace and the ROS demo both draw it this way)."""
    from contour_net.model.antenna import AntennaModel

    antenna = AntennaModel()
    directions = antenna.direction(np.asarray(joint_path, float).reshape(-1, 2))
    depth = float(np.mean(distances)) if len(distances) else antenna.length
    vertices, triangles = scene.mesh()
    return plot_antenna_trace(path, vertices, triangles, np.zeros(3), antenna.length * directions,
                              contact_points, depth_path=depth * directions,
                              antenna_end=depth * directions[-1], title=title)


def plot_accuracy_curves(path, curves: dict, title: str, xlabel: str = 'hidden layer size'):
    """Figures 7C, 10A, 10B: mean accuracy (line) with the min-max band, per curve."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, points in curves.items():
        x = [p['n_hidden'] for p in points]
        mean = [100 * p['accuracy_mean'] for p in points]
        ax.plot(x, mean, marker='o', ms=3, label=label)
        ax.fill_between(x, [100 * p['accuracy_min'] for p in points],
                        [100 * p['accuracy_max'] for p in points], alpha=0.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel('accuracy [%]')
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_accuracy_grid(path, weight_ranges, hidden_sizes, accuracy, title: str):
    """Figure 8: accuracy colour-coded over weight range x hidden layer size."""
    fig, ax = plt.subplots(figsize=(6, 4))
    grid = 100 * np.asarray(accuracy)
    image = ax.imshow(grid, origin='lower', aspect='auto', cmap='viridis')
    ax.set_xticks(range(len(hidden_sizes)), [str(h) for h in hidden_sizes])
    ax.set_yticks(range(len(weight_ranges)), [f'±{w:g}' for w in weight_ranges])
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            ax.text(j, i, f'{grid[i, j]:.0f}', ha='center', va='center', fontsize=7, color='white')
    ax.set_xlabel('hidden layer size')
    ax.set_ylabel('hidden weight range')
    fig.colorbar(image, ax=ax, label='accuracy [%]')
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def plot_algorithms(path, results: dict, title: str):
    """Figure 11: accuracy (median, min-max whiskers) and mean training time per algorithm."""
    names = list(results)
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 0.6 * len(names) + 1.6), sharey=True,
                                      gridspec_kw={'wspace': 0.08})
    for k, name in enumerate(names):
        r = results[name]
        left.errorbar([100 * r['accuracy_median']], [k], xerr=[[100 * (r['accuracy_median'] - r['accuracy_min'])],
                                                               [100 * (r['accuracy_max'] - r['accuracy_median'])]],
                      fmt='s', capsize=4)
    left.set_yticks(range(len(names)), names)
    left.set_xlabel('accuracy [%] (median, min-max)')
    left.grid(alpha=0.3)
    right.barh(range(len(names)), [results[n]['train_s'] for n in names],
               xerr=[results[n]['train_s_sd'] for n in names], color='tab:orange')
    right.tick_params(axis='y', left=False)
    right.set_xlabel('training time per fit [s] (mean ± SD)')
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_step_curves(path, panels: dict, title: str, ylabel: str = 'share reached 35 contacts [%]'):
    """Share of runs that reached a goal by each step: one panel per world, one curve per
    condition (``{panel: {label: {'step': [...], 'share': [...]}}}``), off dashed, on solid."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.8), squeeze=False)
    for ax, (name, curves) in zip(axes[0], panels.items()):
        for k, (label, curve) in enumerate(curves.items()):
            ax.plot(curve['step'], 100 * np.asarray(curve['share']), label=label,
                    ls='--' if label.endswith('off') else '-', color=f'C{k // 2}')
        ax.set_xlabel('control step')
        ax.set_ylabel(ylabel)
        ax.set_ylim(0, 102)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_contacts_study(path, result, title: str):
    """Recognising sooner: accuracy against contacts, the reliability of the confidence before and
    after calibration, and accuracy against the mean contact of an early decision."""
    fig, (curve, diagram, early) = plt.subplots(1, 3, figsize=(14, 4))
    curve.plot(result['contacts'], 100 * np.asarray(result['accuracy']), marker='o', label='shipped recogniser')
    if 'accuracy_full_scan_model' in result:
        curve.plot(result['contacts'], 100 * np.asarray(result['accuracy_full_scan_model']), marker='s', ls='--',
                   label='same network, trained on whole scans only')
    curve.set_xlabel('contacts so far')
    curve.set_ylabel('accuracy [%]')
    curve.legend(fontsize=7)
    diagram.plot([0, 1], [0, 1], color='0.6', lw=1)
    for key, label in (('reliability_before', f'T {result["temperature_before"]:.3g}, ECE {100 * result["ece_before"]:.2f} %'),
                       ('reliability_after', f'T {result["temperature"]:.3g}, ECE {100 * result["ece_after"]:.2f} %')):
        diagram.plot(result[key]['confidence'], result[key]['accuracy'], marker='o', label=label)
    diagram.set_xlabel('confidence')
    diagram.set_ylabel('share right')
    diagram.set_title('reliability (5 to 35 contacts)', fontsize=9)
    diagram.legend(fontsize=7)
    points = result['early']
    early.plot([p['mean_contacts'] for p in points], [100 * p['accuracy'] for p in points], marker='o')
    for p in points:
        early.annotate(f'{p["threshold"]:g}', (p['mean_contacts'], 100 * p['accuracy']), fontsize=7,
                       textcoords='offset points', xytext=(4, -10))
    early.set_xlabel(f'mean contacts per decision (early from {points[0]["min_contacts"]})')
    early.set_ylabel('accuracy [%]')
    early.set_title('early decisions at a confidence threshold', fontsize=9)
    for ax in (curve, diagram, early):
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_unknown_study(path, result, title: str):
    """Unknown objects: the ROC of the novelty score, and its distribution for known and unknown scans."""
    fig, (roc, spread) = plt.subplots(1, 2, figsize=(10, 4))
    roc.plot(result['roc']['false_positive_rate'], result['roc']['true_positive_rate'],
             label=f'silhouette novelty, AUROC {result["auroc"]:.3f}')
    roc.plot([0, 1], [0, 1], color='0.6', lw=1)
    roc.set_xlabel('known scans called unknown')
    roc.set_ylabel('unknown scans called unknown')
    roc.legend(fontsize=7, loc='lower right')
    share = np.linspace(0, 1, len(result['novelty_known']))
    spread.plot(result['novelty_known'], share, label=f'known ({", ".join(result["known"])})')
    spread.plot(result['novelty_unknown'], share, label=f'unknown ({", ".join(result["unknown"])})')
    spread.axvline(result['threshold'], color='black', ls='--', lw=1, label=f'threshold {result["threshold"]:.1f}')
    spread.set_xscale('log')
    spread.set_xlabel('novelty (squared Mahalanobis distance to the nearest class)')
    spread.set_ylabel('share of scans below')
    spread.legend(fontsize=7)
    for ax in (roc, spread):
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_pair_study(path, result, title: str):
    """A pair of feelers: the share of heads decided and right by each sim time, one curve per
    mode (one antenna dashed), each mode's median decision time marked."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    time_s = np.asarray(result['curves']['time_s'])
    for k, (name, row) in enumerate(result['modes'].items()):
        style = '--' if name == 'single' else '-'
        ax.plot(time_s, 100 * np.asarray(result['curves'][name]), style, color=f'C{k}',
                label=f'{name}: {100 * row["accuracy"]:.1f} %, median {row["median_decision_s"]:.1f} s')
        ax.axvline(row['median_decision_s'], color=f'C{k}', lw=0.6, ls=':')
    ax.set_xlabel('sim time [s]')
    ax.set_ylabel('decided and right [%]')
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower right')
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def plot_learn_study(path, result, title: str):
    """Learning a new object: accuracy on unseen scans of it and of the old objects against the
    number of scans it was taught from (the network alone dotted)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    shots = result['shots']
    ax.plot(shots, 100 * np.asarray(result['new_accuracy']), 'o-', label=f'new: {result["new_object"]}')
    ax.plot(shots, 100 * np.asarray(result['new_accuracy_network']), 'o:', color='C0', alpha=0.6,
            label='new, the network alone')
    ax.plot(shots, 100 * np.asarray(result['old_accuracy']), 's-', color='C1',
            label=f'old: {", ".join(result["old_objects"])}')
    ax.axhline(100 * result['old_accuracy_before'], color='C1', ls='--', lw=1, label='old, before teaching')
    ax.set_xscale('log')
    ax.set_xticks(shots)
    ax.set_xticklabels([str(k) for k in shots])
    ax.set_xlabel('scans of the new object taught')
    ax.set_ylabel('accuracy on unseen whole scans (%)')
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower right')
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_cluster_study(path, result, title: str):
    """Groups found without labels: the adjusted Rand index of each method's clusters as found
    (as many as objects) and named from one scan each (ten per object), for 3 and 5 objects."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, objects in zip(axes, (3, 5)):
        rows = [r for r in result['rows'] if r['objects'] == objects]
        methods = list(dict.fromkeys(r['method'] for r in rows))
        found = [next(r['ari_clusters'] for r in rows if r['method'] == m and r['clusters'] == objects) for m in methods]
        named = [max(r['ari_named'] for r in rows if r['method'] == m) for m in methods]
        x = np.arange(len(methods))
        ax.bar(x - 0.2, found, 0.4, label='as many clusters as objects, as found')
        ax.bar(x + 0.2, named, 0.4, label='10 per object, each named from one scan')
        ax.set_xticks(x)
        ax.set_xticklabels(methods)
        ax.set_title(f'{objects} objects: {", ".join(result["objects"][str(objects)])}', fontsize=8)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3, axis='y')
    axes[0].set_ylabel('adjusted Rand index against the objects')
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc='lower center', ncol=2)
    fig.subplots_adjust(bottom=0.17)
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_distance_errors(path, pairs, antenna_length: float, title: str):
    """Each sensed touch's distance error against where the world says it touched (``pairs``: rows
    of (true distance, estimate, sigma)), with the median error per tenth of the shaft."""
    pairs = np.asarray(pairs, float).reshape(-1, 3)
    pairs = pairs[np.isfinite(pairs[:, 1])]
    fig, ax = plt.subplots(figsize=(6, 3.8))
    truth = pairs[:, 0] / antenna_length
    error = (pairs[:, 1] - pairs[:, 0]) / antenna_length
    ax.scatter(truth, 100 * error, s=6, alpha=0.5, label='a touch')
    edges = np.linspace(0, 1, 11)
    centres, medians = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (truth >= lo) & (truth < hi)
        if inside.sum() >= 3:
            centres.append((lo + hi) / 2)
            medians.append(100 * np.median(np.abs(error[inside])))
    ax.plot(centres, medians, 'k-o', ms=3, label='median |error| per tenth')
    ax.axhline(0, color='grey', lw=0.5)
    ax.set_xlabel('where it touched, along the shaft (fraction of its length)')
    ax.set_ylabel('estimate - truth [% of the shaft]')
    ax.set_xlim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)
