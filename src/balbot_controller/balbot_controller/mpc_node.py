"""mpc_node: ``state`` → ``wheel_torque`` by model-predictive control within the battery's voltage (issue 27).

A drop-in for lqr_node: the same topics, QoS, ``enable`` and ``excite`` services, fall latch, gap bridge,
writer guard, readiness and diagnostics, and the same parameters (the weights are the plan's stage
costs), because it is lqr_node (:class:`~balbot_controller.lqr_node.LqrNode`) with another law: each
state's answer is the first voltage of a plan over ``horizon`` that keeps |V| ≤ battery
(:mod:`balbot_controller.mpc`), sent as the torque it gives at the state's wheel speed.

Its own parameters: ``horizon`` [s] and ``solve_time_limit`` [s]. A solve that fails, or that DAQP
stops at the time limit, is answered by the discrete LQR's −K_d z clipped to ±battery (the plan the MPC
makes wherever no limit binds) and counted: ``mpc_fallbacks_failed``, ``mpc_fallbacks_late`` in
diagnostics, beside ``mpc_solves``, ``mpc_solve_p50/p99/max`` [s] and ``mpc_saturated_share`` (plans
whose first voltage is at the battery).

Run: ``ros2 run balbot_controller mpc_node --ros-args --params-file config/balbot.yaml`` in lqr_node's
place (one of the two: a second writer of ``wheel_torque`` makes each refuse to arm).
"""

import math

import numpy as np

from balbot_controller.lqr_design import WeightError, validate_weights
from balbot_controller.lqr_node import LqrNode, release
from balbot_controller.mpc import DEFAULT_HORIZON, MpcLaw, VoltageMpc
from balbot_node.runtime import run_node

__all__ = ['MpcNode', 'main']


class MpcNode(LqrNode):
    def __init__(self):
        super().__init__('mpc_node')

    def declare_law_parameters(self, declare):
        period = self.robot.controller.control_period
        self.horizon = declare('horizon', DEFAULT_HORIZON, 'MPC: how far the voltage plan looks ahead', 's',
                               period, 2.0)
        self.solve_time_limit = declare('solve_time_limit', 0.6 * period,
                                        'MPC: a longer solve is stopped and the LQR fallback sent', 's', 1e-5,
                                        period)

    def design(self, weights, input_weight):
        validate_weights(weights, input_weight)
        try:
            controller = VoltageMpc(self.robot, self.horizon, state_weights=weights, input_weight=input_weight,
                                    time_limit=self.solve_time_limit)
        except (ValueError, np.linalg.LinAlgError) as error:
            raise WeightError(f'no MPC for these weights: {error}') from error
        law = MpcLaw(controller)
        return law.gain, law

    def describe_law(self):
        law = self.controller.law
        return (f'MPC over {law.controller.horizon_steps} periods within +-{law.controller.battery:g} V, '
                f'fallback K_d = {np.round(law.gain, 3).tolist()} (V = -K_d [x, V_lag])')

    def record_law(self):
        law, health = self.controller.law, self.health
        health.record('mpc_solves', law.solves)
        health.record('mpc_fallbacks_failed', law.fallbacks['failed'])
        health.record('mpc_fallbacks_late', law.fallbacks['late'])
        health.record('mpc_saturated_share', law.saturated / law.solves if law.solves else 0.0)
        if law.solve_times.samples:
            health.record('mpc_solve_p50', law.solve_times.percentile(0.5))
            health.record('mpc_solve_p99', law.solve_times.percentile(0.99))
            health.record('mpc_solve_max', law.solve_times.maximum)
        else:
            health.record('mpc_solve_p50', math.nan)


def main(args=None):
    run_node('mpc_node', MpcNode, args, release)


if __name__ == '__main__':
    main()
