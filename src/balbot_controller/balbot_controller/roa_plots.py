"""Figures of the region-of-attraction command: outcome maps and sweep curves."""

import numpy as np

from balbot_controller.recovery import OUTCOME_NAMES


def plot_maps(maps, tilts, rates, path):
    """One panel per controller: outcome over tilt × tilt rate."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colours = ('#2a9d8f', '#e9c46a', '#e76f51')
    figure, axes = plt.subplots(1, len(maps), figsize=(5.5 * len(maps), 4.5), squeeze=False)
    for axis, (title, codes) in zip(axes[0], maps.items(), strict=True):
        axis.pcolormesh(np.degrees(tilts), np.degrees(rates), codes, cmap=ListedColormap(colours), vmin=-0.5,
                        vmax=2.5, shading='nearest')
        axis.set_title(title, fontsize=9)
        axis.set_xlabel('initial tilt theta0 [deg]')
        axis.set_ylabel('initial tilt rate [deg/s]')
    axes[0][0].legend(handles=[Patch(color=c, label=n) for c, n in zip(colours, OUTCOME_NAMES, strict=True)],
                      loc='upper right', fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_sweeps(com_rows, voltage_rows, timing_rows, path):
    """Recovery angle against COM height, battery voltage and control rate/delay."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, (ax_com, ax_volt, ax_rate) = plt.subplots(1, 3, figsize=(15, 4.2))
    for name in dict.fromkeys(r['controller'] for r in com_rows):
        rows = [r for r in com_rows if r['controller'] == name]
        ax_com.plot([r['com_height_m'] * 1e3 for r in rows], [r['recovery_deg'] for r in rows], 'o-', label=name)
        ax_com.plot([r['com_height_m'] * 1e3 for r in rows], [r['no_fall_deg'] for r in rows], 'x:', alpha=0.6,
                    label=f'{name}: does not fall')
    ax_com.set_xlabel('COM height L [mm] (Table 3 rows, paper_a1)')
    for name in dict.fromkeys(r['controller'] for r in voltage_rows):
        rows = [r for r in voltage_rows if r['controller'] == name]
        ax_volt.plot([r['battery_voltage_v'] for r in rows], [r['recovery_deg'] for r in rows], 'o-', label=name)
        ax_volt.plot([r['battery_voltage_v'] for r in rows], [r['no_fall_deg'] for r in rows], 'x:', alpha=0.6,
                     label=f'{name}: does not fall')
    ax_volt.set_xlabel('battery voltage [V]')
    for name in dict.fromkeys(r['controller'] for r in timing_rows):
        for delay in sorted({r['delay_samples'] for r in timing_rows}):
            rows = [r for r in timing_rows if r['controller'] == name and r['delay_samples'] == delay]
            ax_rate.plot([r['control_rate_hz'] for r in rows], [r['recovery_deg'] for r in rows], 'o-',
                         label=f'{name}, delay {delay}')
    ax_rate.set_xscale('log')
    ax_rate.set_xlabel('control rate [Hz]')
    for axis in (ax_com, ax_volt, ax_rate):
        axis.set_ylabel('recovery angle [deg]')
        axis.grid(True)
        if axis.lines:
            axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
