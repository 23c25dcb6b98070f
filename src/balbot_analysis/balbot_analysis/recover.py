"""recover: make a complete bag of one whose recorder was killed.

    recover BAG OUTPUT

Like ``ros2 bag reindex``: the messages up to the recorder's last flush,
with their topics, types and QoS, go into a new bag at OUTPUT (same storage)
with summary and ``metadata.yaml``, for ``ros2 bag``, Foxglove or
PlotJuggler. BAG is left as it is; an existing OUTPUT is refused.
"""

import argparse
import sys
from pathlib import Path

from balbot_analysis.bag_io import BagError, recover


def main(argv=None):
    parser = argparse.ArgumentParser(prog='recover', description=__doc__.split('\n')[0])
    parser.add_argument('bag', type=Path, help='bag directory (or its .mcap/.db3 file)')
    parser.add_argument('output', type=Path, help='new bag directory to create')
    arguments = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        count = recover(arguments.bag, arguments.output)
    except BagError as error:
        print(f'recover: error: {error}', file=sys.stderr)
        return 1
    print(f'recovered {count} messages into {arguments.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
