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
