"""The recorder's parameters (tspfl_ros.parameters schema; no rclpy).

All of them are read at start-up (read-only): the recorder opens its bag
and subscribes once.
"""

from __future__ import annotations

from tspfl_ros.parameters import Param

PARAMS = (
    Param('output', '', 'bag directory to create (must not exist); "" = '
                        'bags/<YYYY-MM-DD_HH-MM-SS> in the working directory'),
    Param('topics', [''], 'extra topics, "NAME" (type taken from the ROS '
                          'graph once a publisher appears) or '
                          '"NAME:pkg/msg/Type"'),
    Param('record_suite', True, "record the suite's topics (SUITE_TOPICS); "
                                "false: only the 'topics' parameter"),
    Param('all_topics', False, 'also record every other topic that appears '
                               '(like ros2 bag record --all)'),
    Param('flush_period', 1.0, 's of wall time: at most this long between '
                               'checkpoints (what a SIGKILL can lose)',
          low=0.01, high=3600.0),
    Param('chunk_size', 1048576, 'bytes: uncompressed MCAP chunk size at '
                                 'which a chunk is closed before its '
                                 'checkpoint', low=1024, high=1_000_000_000),
    Param('compression', 'zstd', "chunk compression: 'zstd', 'lz4' or 'none'",
          choices=('zstd', 'lz4', 'none')),
    Param('queue_depth', 10000, 'messages: reader queue per volatile topic '
                                '(keep last): 10 s at 1 kHz of backlog '
                                'before a drop', low=1, high=1_000_000),
    Param('discovery_period', 0.5, 's of wall time between looks at the ROS '
                                   'graph for topics still to subscribe',
          low=0.01, high=60.0),
    Param('log_checkpoints', False, 'log a line at every checkpoint '
                                    '(messages on disk per topic)'),
)
