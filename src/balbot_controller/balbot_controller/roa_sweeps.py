"""Recovery angles as table rows, swept over Table 3's COM rows, battery voltage, control rate and delay."""

import math

import numpy as np

from balbot_controller.design_report import TABLE3_SHAFT_MASSES_G, sweep_row
from balbot_controller.recovery import UNSETTLED, Setting, recovery_angles
from balbot_controller.sampled_loop import sampled_loop_radius
from balbot_controller.weight_search import Controller, weight_search

DEFAULT_VOLTAGES = (4.5, 6.0, 7.4, 9.0, 12.0, 13.5)  # V; the Qik 2s9v1 accepts 4.5-13.5 V
DEFAULT_RATES = (100.0, 200.0, 500.0, 1000.0)  # Hz
DEFAULT_DELAYS = (0, 1, 2)  # control samples


def angle_rows(setting, simulator, model, controllers, battery_voltage=None, **labels):
    """Recovery and no-fall angles of each controller under one setting, as table rows."""
    gains = np.array([c.gain for c in controllers])
    search = (setting.max_tilt, setting.tolerance, setting.points_per_round)
    strict = recovery_angles(simulator, gains, setting.criterion, battery_voltage, *search)
    no_fall = recovery_angles(simulator, gains, setting.criterion, battery_voltage, *search, accept=UNSETTLED)
    rows = []
    for i, controller in enumerate(controllers):
        radius = sampled_loop_radius(model, controller.gain, simulator.control_period,
                                     simulator.lag_time_constant, simulator.delay_samples)
        rows.append({**labels, 'controller': controller.name, 'recovery_deg': math.degrees(strict.angle[i]),
                     'no_fall_deg': math.degrees(no_fall.angle[i]), 'sampled_loop_radius': radius,
                     'reached_max_tilt': bool(np.isnan(strict.first_failure[i])),
                     'gain_text': '[' + ', '.join(f'{k:.4g}' for k in controller.gain) + ']'})
    return rows


def com_sweep(setting, search_candidates, log=print):
    """Table 3's rows (paper_a1): Table 3's own K and the best K found for each row."""
    rows = []
    for shaft_mass_g in TABLE3_SHAFT_MASSES_G:
        row = sweep_row(shaft_mass_g)
        row_setting = Setting(**{**setting.__dict__, 'robot': row.robot})
        best, _ = weight_search(row_setting, row.model, candidates=search_candidates, refinements=1,
                                log=lambda _text: None)
        table3 = Controller('Table 3 K of this row', row.design.gain, 'Table 3')
        controllers = [table3] + ([best] if best else [])
        labels = {'head_mass_g': row.head_mass * 1e3, 'com_height_m': row.robot.body.com_height}
        found = angle_rows(row_setting, row_setting.simulator(), row.model, controllers, **labels)
        log(f'  COM L = {row.robot.body.com_height:.4f} m: ' +
            ', '.join(f"{r['controller']} {r['recovery_deg']:.2f} deg" for r in found))
        rows += found
    return rows


def voltage_sweep(setting, model, controllers, voltages=DEFAULT_VOLTAGES):
    """Recovery angles over battery voltage, all voltages in one batch per search."""
    simulator = setting.simulator()
    grid = [(v, c) for v in voltages for c in controllers]
    rows = angle_rows(setting, simulator, model, [c for _v, c in grid], np.array([v for v, _c in grid]))
    for row, (voltage, _controller) in zip(rows, grid, strict=True):
        row['battery_voltage_v'] = voltage
    return rows


def timing_sweep(setting, model, controllers, rates=DEFAULT_RATES, delays=DEFAULT_DELAYS):
    """Recovery angles over control rate and delay (in control samples)."""
    rows = []
    for rate in rates:
        for delay in delays:
            simulator = setting.simulator(control_period=1.0 / rate, delay_samples=delay)
            rows += angle_rows(setting, simulator, model, controllers, control_rate_hz=rate, delay_samples=delay,
                               delay_s=delay / rate)
    return rows
