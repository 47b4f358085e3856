"""
PNG plot of a solved grasp sequence: normal forces, friction use, required mu.

matplotlib is imported inside :func:`plot_series` only, and through its
object-oriented API with the Agg canvas, so the library never needs it and the
global pyplot backend of the caller is left alone.
"""

import numpy as np


def _spans(mask):
    """Return ``[(start, stop), ...]`` index ranges where ``mask`` is True."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _shade(ax, t, mask, **kwargs):
    """Shade the time spans where ``mask`` holds, half a sample either side."""
    if len(t) == 0:
        return
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    first = True
    for start, stop in _spans(mask):
        label = kwargs.pop('label', None) if first else None
        ax.axvspan(t[start] - dt / 2, t[stop - 1] + dt / 2, label=label, lw=0, **kwargs)
        first = False


def plot_series(path, t, normal_forces, friction_use, required_mu, mu, infeasible,
                invalid=None, title='grasp friction'):
    """
    Write a three-panel PNG of a solved sequence of grasps.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file (PNG).
    t : array-like, shape (n,)
        Time of each pair [s].
    normal_forces : array-like, shape (n, 3)
        Normal force per finger [N].
    friction_use : array-like, shape (n, 3)
        ``|F_i| / (mu_i N_i)`` per finger (1 = on the edge of the friction cone).
    required_mu : array-like, shape (n,)
        Smallest friction coefficient that holds the load.
    mu : float or array-like, shape (3,)
        The friction coefficient used, drawn as a reference line.
    infeasible : array-like of bool, shape (n,)
        Pairs the solver could not hold; shaded red.
    invalid : array-like of bool, shape (n,), optional
        Pairs with a bad grasp (no solve); shaded grey.
    title : str
        Figure title.

    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(t, dtype=float)
    n_forces = np.asarray(normal_forces, dtype=float).reshape(-1, 3)
    use = np.asarray(friction_use, dtype=float).reshape(-1, 3)
    req = np.asarray(required_mu, dtype=float).reshape(-1)
    infeasible = np.asarray(infeasible, dtype=bool).reshape(-1)
    invalid = (np.zeros_like(infeasible) if invalid is None
               else np.asarray(invalid, dtype=bool).reshape(-1))
    mu = np.broadcast_to(np.asarray(mu, dtype=float), (3,))

    fig = Figure(figsize=(10, 7.5), layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    colors = ['tab:blue', 'tab:orange', 'tab:green']
    for i in range(3):
        axes[0].plot(t, n_forces[:, i], color=colors[i], lw=1.2, label=f'finger {i + 1}')
        axes[1].plot(t, use[:, i], color=colors[i], lw=1.2, label=f'finger {i + 1}')
    axes[0].set_ylabel('normal force N$_i$ [N]')
    axes[1].axhline(1.0, color='k', lw=0.8, ls='--', label='cone edge')
    axes[1].set_ylabel(r'friction use $|F_i| / (\mu N_i)$')
    axes[2].plot(t, req, color='tab:purple', lw=1.2, label=r'required $\mu$')
    if np.allclose(mu, mu[0]):
        axes[2].axhline(mu[0], color='k', lw=0.8, ls='--', label=rf'$\mu$ = {mu[0]:g}')
    else:
        for i in range(3):
            axes[2].axhline(mu[i], color=colors[i], lw=0.8, ls='--',
                            label=rf'$\mu_{i + 1}$ = {mu[i]:g}')
    axes[2].set_ylabel(r'required $\mu$')
    axes[2].set_xlabel('time [s]')
    for k, ax in enumerate(axes):
        _shade(ax, t, infeasible, color='tab:red', alpha=0.18,
               label='infeasible' if k == 0 else None)
        _shade(ax, t, invalid, color='0.5', alpha=0.25,
               label='invalid grasp' if k == 0 else None)
        ax.grid(True, lw=0.3)
        ax.legend(loc='upper right', fontsize=8, ncols=2)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    return path
