"""rclpy QoS profiles made from the contract's plain-data QoS (:mod:`balbot_model.interface`)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from balbot_model import interface

__all__ = ['profile', 'SENSOR_DATA', 'SENSOR_STREAM', 'DIAGNOSTICS']

_RELIABILITY = {'best_effort': ReliabilityPolicy.BEST_EFFORT, 'reliable': ReliabilityPolicy.RELIABLE}
_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE, 'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def profile(spec):
    """A :class:`rclpy.qos.QoSProfile` for a contract QoS dict such as ``interface.QOS_SENSOR_DATA``."""
    return QoSProfile(
        reliability=_RELIABILITY[spec['reliability']],
        history=_HISTORY[spec['history']],
        depth=spec['depth'],
        durability=_DURABILITY[spec['durability']],
    )


SENSOR_DATA = profile(interface.QOS_SENSOR_DATA)
SENSOR_STREAM = profile(interface.QOS_SENSOR_STREAM)
DIAGNOSTICS = profile(interface.QOS_DIAGNOSTICS)
