"""Outgoing messages as CDR bytes: serialized once, then only the numbers change.

rclpy converts a message from Python to C field by field on every
``publish``: 44 µs of CPU for a ``sensor_msgs/Imu`` and 53 µs for a
``JointState`` at 1 kHz on the project's two-core machine, against
publishing the same bytes (``bench/README.md``, "Pre-serialized
publishing"). The loop's messages change only in numbers: the stamps, the
wheel and pitch values, the IMU vectors. Their names, frame ids and
sequence lengths stay. So a :class:`CdrTemplate` serializes the message
once, finds where each changing field sits in those bytes, and per publish
writes the new numbers there (:mod:`struct`); the node publishes the bytes
(rclpy's ``Publisher.publish`` takes serialized data).

The bytes are the ones a typed ``publish`` puts on the wire. rclpy's
``serialize_message`` does not give those: it leaves CDR's alignment
padding uninitialised and its length 4-8 bytes over for a JointState (100
bytes for the 96 that go out), which rosbags, and so the bag tools, refuse.
rosbags reads its values back and serializes them as the wire has them
(``tests/integration/test_cdr_wire.py`` compares with what a typed publish
sends). At construction the template checks that its output is that
serialization of the message with other values in every field it writes,
and refuses to be built otherwise. Anything that changes the layout (a
string, a sequence's length) is not a field it can write: build a new
template, or publish the rclpy message, for that.
"""

import struct

from rclpy.serialization import serialize_message
from rosbags.serde import SerdeError

from balbot_node.cdr_input import TYPESTORE, typename

__all__ = ['STAMP_FIELDS', 'CdrTemplate', 'wire_bytes']

#: A header's stamp as two fields, for the messages that carry one
STAMP_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec')

#: rosidl type name -> struct format of one value
_SCALARS = {'double': 'd', 'int32': 'i', 'uint32': 'I'}


class CdrTemplate:
    """The CDR bytes of ``message``, with ``fields`` rewritten by :meth:`pack`.

    Parameters
    ----------
    message : rclpy message
        Everything that stays is set: names, frame id, constant covariances,
        and every sequence at the length it will keep.
    fields : sequence of str
        Dotted paths of the fields that change, e.g. ``'header.stamp.sec'``,
        ``'position'``: float64, int32 or uint32 scalars, or float64 arrays
        and sequences (written whole, at their length in ``message``).

    Raises
    ------
    ValueError
        If a field is of another type, or the layout found does not give
        the message's serialization back.
    """

    def __init__(self, message, fields):
        self.message_type = type(message)
        self.template = wire_bytes(message)
        little_endian = self.template[1] == 1  # the CDR encapsulation header: 0x0001 is CDR_LE
        order = '<' if little_endian else '>'
        self.writers = []
        found = []  # (parent, name, a value other than the template's) per field, for the self-check
        for index, path in enumerate(fields):
            parent, name = _parent(message, path)
            kind = parent.get_fields_and_field_types()[name]
            if kind in _SCALARS:
                count, layout = None, struct.Struct(order + _SCALARS[kind])
                other = 0.5 + index if kind == 'double' else 1000 + index
            elif kind == 'sequence<double>' or (kind.startswith('double[') and kind.endswith(']')):
                count = len(getattr(parent, name))
                layout = struct.Struct(f'{order}{count}d')
                other = [0.25 * (index + k + 1) for k in range(count)]
            else:
                raise ValueError(f'{path}: {kind} is not a number or an array of float64')
            offset = self._find(message, parent, name, count, layout)
            self.writers.append((layout.pack_into if count is None else _array_writer(layout), offset))
            found.append((parent, name, other))
        self._check(message, found)

    def pack(self, *values):
        """The message's bytes with ``values``, one per field in the order given (an array as a sequence)."""
        data = bytearray(self.template)
        for (write, offset), value in zip(self.writers, values, strict=True):
            write(data, offset, value)
        return bytes(data)

    def _find(self, message, parent, name, count, layout):
        """Offset of the field in the template: where a sentinel value shows up in its bytes."""
        if count is None:
            sentinel = 1.2345678901234567e-300 if layout.format[-1] == 'd' else 0x5EC7_1E1A
            marker = layout.pack(sentinel)
        else:
            sentinel = [1.2345678901234567e-300 * (k + 2) for k in range(count)]
            marker = layout.pack(*sentinel)
        data = _wire_bytes_with(message, [(parent, name, sentinel)])
        offset = data.find(marker)
        if offset < 0 or data.find(marker, offset + 1) >= 0 or len(data) != len(self.template):
            raise ValueError(f'{name}: no single place in the serialized {self.message_type.__name__}')
        return offset

    def _check(self, message, found):
        """Other values in every field: the packed bytes must be the serialization of the same message."""
        if self.pack(*(other for *_, other in found)) != _wire_bytes_with(message, found):
            raise ValueError(f'the layout found for {self.message_type.__name__} does not give its serialization')


def wire_bytes(message):
    """``message`` serialized as a typed publish sends it: zeroed padding, the exact length (module docstring)."""
    name = typename(type(message))
    data = serialize_message(message)
    for surplus in range(9):  # rosbags accepts up to 3 bytes after the last field: find a length it takes
        try:
            values = TYPESTORE.deserialize_cdr(data[:len(data) - surplus], name)
        except SerdeError:
            continue
        return bytes(TYPESTORE.serialize_cdr(values, name))
    raise ValueError(f'rosbags cannot read rclpy\'s serialization of {name}')


def _wire_bytes_with(message, changes):
    """:func:`wire_bytes` of ``message`` with ``(parent, name, value)`` set, then left as it was."""
    originals = [(parent, name, getattr(parent, name)) for parent, name, _ in changes]
    try:
        for parent, name, value in changes:
            setattr(parent, name, value)
        return wire_bytes(message)
    finally:
        for parent, name, original in originals:
            setattr(parent, name, original)


def _parent(message, path):
    *parents, name = path.split('.')
    for part in parents:
        message = getattr(message, part)
    return message, name


def _array_writer(layout):
    def write(data, offset, values):
        layout.pack_into(data, offset, *values)

    return write
