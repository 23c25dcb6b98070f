"""Parameter tolerances: distributions over a parameter set's fields, and drawing robots from them.

A tolerances file (YAML; the shipped one is
``balbot_model/parameter_sets/tolerances/mr_struggles_v1_1_tolerances.yaml``)
says how far each listed field of a parameter set may be from nominal::

    parameter_set: mr_struggles_v1_1        # the set the bounds are about
    parameters:
      body.com_height:                      # section.field of the parameter set
        kind: uniform
        low: {value: 58.6, unit: mm}
        high: {value: 68.6, unit: mm}

Kinds (:data:`DISTRIBUTION_KINDS`), each with exactly these keys besides ``kind``:

``uniform``
    ``low``, ``high``: every value in [low, high) equally likely.
``log_uniform``
    ``low``, ``high``, both > 0: log(value) uniform, for factors such as
    "×[0.5, 2]".
``normal``
    ``mean``, ``std``, ``low``, ``high``: a normal distribution truncated to
    [low, high] (masses and lengths must stay positive, so an unbounded
    support is never allowed).

Every quantity is ``{value, unit}`` in a unit of that field
(:mod:`balbot_model.units`), the same unit throughout one entry; draws are
made in that unit and written into the parameter document, so a zero-width
entry at the nominal value reproduces the nominal set to the bit.

Validation is :mod:`balbot_model.params`'s own. Binding a tolerances file to
a nominal document (:meth:`Tolerances.bind`) builds the set at each end of
every support with :func:`balbot_model.params.from_dict`: a bound outside the
field's physical range (a mass ≤ 0, a damping < 0, an efficiency > 1) is
refused there, with the field named, and every drawn set is built by
``from_dict`` too. Only the fields the closed-loop simulation reads (the
``body``, ``motor`` and ``drive`` sections) can vary; ``motor.count`` is a
whole number and cannot.

Drawing is indexed by sample, not by how the samples are split into tasks:
sample ``i`` takes its uniforms from block ``i // DRAW_BLOCK`` of the
stream ``numpy.random.SeedSequence(seed, spawn_key=(block,))`` (the same
child ``SeedSequence(seed).spawn(block + 1)[block]`` gives), one row of
``rng.random((DRAW_BLOCK, parameters))`` per sample, mapped through each
entry's inverse CDF. So the draws of a study depend only on the seed and the
tolerances, never on chunk sizes, worker counts or the order tasks run in,
and the first n samples of a larger study are the n-sample study.
"""

import copy
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from scipy.special import ndtr, ndtri

from balbot_model import params
from balbot_model.file_limits import FileRefusedError, read_bytes

__all__ = [
    'DISTRIBUTION_KINDS',
    'DRAW_BLOCK',
    'VARIABLE_SECTIONS',
    'Tolerance',
    'ToleranceError',
    'Tolerances',
    'load_tolerances',
    'parse_tolerances',
    'shipped_tolerances_path',
    'uniform_draws',
]

#: kind -> the quantities it needs, besides ``kind``
DISTRIBUTION_KINDS = {
    'uniform': ('low', 'high'),
    'log_uniform': ('low', 'high'),
    'normal': ('mean', 'std', 'low', 'high'),
}
#: samples per random-stream block; part of what a seed means, so never change it quietly
DRAW_BLOCK = 64
#: sections whose fields the batch simulation reads (sensors and estimator are not simulated, and the
#: controller is the nominal one by definition)
VARIABLE_SECTIONS = ('body', 'motor', 'drive')
_FIXED_FIELDS = {'motor.count'}  # a whole number: a continuous draw would only be refused
SHIPPED_NAME = 'mr_struggles_v1_1_tolerances.yaml'


class ToleranceError(ValueError):
    """A tolerances file is malformed or leaves a parameter's range; the one-line message says where."""


def shipped_tolerances_path(name=SHIPPED_NAME):
    """Path of a tolerances file shipped with balbot_model (``parameter_sets/tolerances/``)."""
    return Path(str(resources.files('balbot_model') / 'parameter_sets' / 'tolerances' / name))


@dataclass(frozen=True)
class Tolerance:
    """One field's distribution; numbers in ``unit`` (the file's, not SI).

    :param parameter: ``section.field`` of the parameter set.
    :param kind: one of :data:`DISTRIBUTION_KINDS`.
    :param unit: the unit of every number below.
    :param low: lower end of the support.
    :param high: upper end of the support.
    :param mean: centre of a ``normal`` (None otherwise).
    :param std: standard deviation of a ``normal`` before truncation (None otherwise).
    """

    parameter: str
    kind: str
    unit: str
    low: float
    high: float
    mean: float = None
    std: float = None

    @property
    def section(self):
        return self.parameter.split('.', 1)[0]

    @property
    def field(self):
        return self.parameter.split('.', 1)[1]

    def quantile(self, u):
        """Values for uniforms ``u`` in [0, 1): the inverse CDF, in :attr:`unit`.

        A zero-width support returns ``low`` itself (no arithmetic), so a
        pinned entry reproduces its bound exactly.
        """
        u = np.asarray(u, dtype=float)
        if self.low == self.high or (self.kind == 'normal' and self.std == 0.0):
            return np.full(u.shape, self.low if self.kind != 'normal' else self.mean)
        if self.kind == 'uniform':
            return self.low + (self.high - self.low) * u
        if self.kind == 'log_uniform':
            low, high = math.log(self.low), math.log(self.high)
            return np.clip(np.exp(low + (high - low) * u), self.low, self.high)
        # normal, truncated: map u into [Φ(a), Φ(b)] and back through Φ⁻¹
        lower, upper = ndtr((self.low - self.mean) / self.std), ndtr((self.high - self.mean) / self.std)
        value = self.mean + self.std * ndtri(lower + (upper - lower) * u)
        return np.clip(value, self.low, self.high)  # Φ⁻¹ rounding must not step outside the checked support

    def describe(self):
        """The entry as plain data, for a report."""
        entry = {'kind': self.kind, 'unit': self.unit, 'low': self.low, 'high': self.high}
        if self.kind == 'normal':
            entry.update(mean=self.mean, std=self.std)
        return entry


def uniform_draws(seed, start, stop, count):
    """Uniforms in [0, 1) for samples ``start`` to ``stop`` − 1, shape (stop − start, count).

    Sample ``i`` is row ``i % DRAW_BLOCK`` of block ``i // DRAW_BLOCK``
    (module docstring), whatever range it is asked for in.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ToleranceError(f'seed must be a whole number >= 0, got {seed!r}')
    if not 0 <= start <= stop:
        raise ValueError(f'need 0 <= start <= stop, got {start}, {stop}')
    rows = []
    for block in range(start // DRAW_BLOCK, -(-stop // DRAW_BLOCK)):
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(block,)))
        draws = rng.random((DRAW_BLOCK, count))
        first = block * DRAW_BLOCK
        rows.append(draws[max(start - first, 0):min(stop - first, DRAW_BLOCK)])
    return np.concatenate(rows, axis=0) if rows else np.empty((0, count))


@dataclass(frozen=True)
class Tolerances:
    """A parsed tolerances file (:func:`parse_tolerances`).

    :param source: where it came from, for messages.
    :param parameter_set: the set its bounds were written for (None if not said).
    :param entries: one :class:`Tolerance` per varied field, in file order.
    """

    source: str
    parameter_set: str
    entries: tuple

    @property
    def names(self):
        """``section.field`` of each entry, in order."""
        return tuple(entry.parameter for entry in self.entries)

    def bind(self, nominal_document, source='<nominal>'):
        """Check every entry against a nominal parameter document; refuse with :class:`ToleranceError`.

        Unknown parameters, units of the wrong dimension and supports that
        leave a field's physical range are found here, by building the set
        at each end of each support with :func:`balbot_model.params.from_dict`.

        :param nominal_document: the parameter set as parsed YAML (:func:`balbot_model.params.load_document`).
        :param source: the nominal set's name or path, for messages.
        """
        drawable = drawable_parameters(nominal_document)
        for entry in self.entries:
            if entry.parameter not in drawable:
                raise ToleranceError(f'{self.source}: unknown parameter {entry.parameter!r} '
                                     f'(drawable in {source}: {", ".join(drawable)})')
            ends = [('low', entry.low), ('high', entry.high)]
            for which, value in ends:
                document = copy.deepcopy(nominal_document)
                document[entry.section][entry.field] = {'value': value, 'unit': entry.unit}
                try:
                    params.from_dict(document, source=self.source)
                except params.ParameterError as error:
                    raise ToleranceError(f'{error} (the {which} bound of its {entry.kind} distribution: '
                                         f'{value:g} {entry.unit})') from error

    def values(self, uniforms):
        """Drawn values, shape (n, parameters), each column in its entry's unit."""
        uniforms = np.asarray(uniforms, dtype=float)
        if not self.entries:
            return np.empty((uniforms.shape[0], 0))
        return np.column_stack([entry.quantile(uniforms[:, j]) for j, entry in enumerate(self.entries)])

    def draw(self, seed, start, stop):
        """Values of samples ``start`` to ``stop`` − 1 (see :func:`uniform_draws`), in the entries' units."""
        return self.values(uniform_draws(seed, start, stop, len(self.entries)))

    def robot(self, nominal_document, row, source='<drawn>'):
        """The parameter set with one row of :meth:`values` written in, through ``params.from_dict``."""
        document = copy.deepcopy(nominal_document)
        for entry, value in zip(self.entries, row, strict=True):
            document[entry.section][entry.field] = {'value': float(value), 'unit': entry.unit}
        return params.from_dict(document, source=source)

    def si_values(self, robot):
        """The varied fields of a built set, in SI, in entry order."""
        return [float(getattr(getattr(robot, entry.section), entry.field)) for entry in self.entries]


def drawable_parameters(nominal_document):
    """``section.field`` of every scalar ``{value, unit}`` field the simulation reads, in document order."""
    names = []
    for section in VARIABLE_SECTIONS:
        for field, entry in (nominal_document.get(section) or {}).items():
            name = f'{section}.{field}'
            scalar = isinstance(entry, dict) and set(entry) == {'value', 'unit'} and not isinstance(
                entry['value'], list)
            if scalar and name not in _FIXED_FIELDS:
                names.append(name)
    return names


def load_tolerances(path):
    """Read and parse a tolerances file (size-limited like a parameter set); :class:`ToleranceError` if bad."""
    path = Path(path)
    try:
        document = yaml.safe_load(read_bytes(path, what='tolerances file'))
    except FileRefusedError as error:
        raise ToleranceError(str(error)) from error
    except OSError as error:
        raise ToleranceError(f'{path}: cannot read: {error}') from error
    except yaml.YAMLError as error:
        raise ToleranceError(f'{path}: not valid YAML: {" ".join(str(error).split())}') from error
    return parse_tolerances(document, source=str(path))


def parse_tolerances(document, source='<tolerances>'):
    """Parse a tolerances document (parsed YAML); the shape only, :meth:`Tolerances.bind` checks ranges."""

    def fail(where, message):
        raise ToleranceError(f'{source}: {where}: {message}' if where else f'{source}: {message}')

    if not isinstance(document, dict):
        fail('', 'the file must hold a mapping')
    unknown = sorted(set(document) - {'parameter_set', 'parameters'})
    if unknown:
        fail(unknown[0], 'unknown key (known: parameter_set, parameters)')
    parameters = document.get('parameters')
    if not isinstance(parameters, dict) or not parameters:
        fail('parameters', 'must be a non-empty mapping of section.field to a distribution')
    parameter_set = document.get('parameter_set')
    if parameter_set is not None and not isinstance(parameter_set, str):
        fail('parameter_set', 'must be a parameter set name')
    entries = []
    for name, raw in parameters.items():
        if not isinstance(name, str) or name.count('.') != 1:
            fail(str(name), 'must name a field as section.field, e.g. body.com_height')
        if not isinstance(raw, dict):
            fail(name, 'must be a mapping with kind and its bounds')
        kind = raw.get('kind')
        if kind not in DISTRIBUTION_KINDS:
            fail(name, f'unknown distribution kind {kind!r} (known: {", ".join(DISTRIBUTION_KINDS)})')
        needed = DISTRIBUTION_KINDS[kind]
        extra = sorted(set(raw) - {'kind', *needed})
        missing = [key for key in needed if key not in raw]
        if extra or missing:
            fail(name, f'{kind} takes exactly {", ".join(needed)}'
                       f' ({"unknown " + extra[0] if extra else "missing " + missing[0]})')
        numbers, units = {}, set()
        for key in needed:
            quantity = raw[key]
            if not isinstance(quantity, dict) or set(quantity) != {'value', 'unit'}:
                fail(f'{name}.{key}', 'must be {value: ..., unit: ...}')
            value = quantity['value']
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                fail(f'{name}.{key}', f'value {value!r} is not a finite number')
            numbers[key] = float(value)
            units.add(str(quantity['unit']))
        if len(units) != 1:
            fail(name, f'use one unit throughout an entry, got {", ".join(sorted(units))}')
        if numbers['low'] > numbers['high']:
            fail(name, f'low ({numbers["low"]:g}) is above high ({numbers["high"]:g})')
        if kind == 'log_uniform' and numbers['low'] <= 0.0:
            fail(name, f'log_uniform needs low > 0, got {numbers["low"]:g}')
        if kind == 'normal':
            if numbers['std'] < 0.0:
                fail(name, f'std must be >= 0, got {numbers["std"]:g}')
            if not numbers['low'] <= numbers['mean'] <= numbers['high']:
                fail(name, 'mean must lie within [low, high]')
            if numbers['std'] > 0.0 and numbers['low'] == numbers['high']:
                fail(name, 'a normal with std > 0 needs low < high')
        entries.append(Tolerance(parameter=name, kind=kind, unit=units.pop(), **numbers))
    return Tolerances(source=source, parameter_set=parameter_set, entries=tuple(entries))
