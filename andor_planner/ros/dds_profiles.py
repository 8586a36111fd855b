"""The Fast DDS profiles of the planner node's process: timing and resource limits that the
ROS QoS profiles cannot set.

Two defaults matter at the node's edges (config/fastdds_node.xml holds the numbers and says
why; test_dds_profiles checks them against interface.py): its reliable writers ask for
acknowledgements far more often than Fast DDS's every 3 s (the answers' flow control,
answers.py, waits for them), and its keep-all report subscriptions hold as many reports
not taken yet as the node's report queue (`REPORT_QUEUE_DEPTH`) rather than 5000. Fast DDS
reads the file named by FASTRTPS_DEFAULT_PROFILES_FILE when ROS starts; a user who set that
variable keeps their own profiles.
"""
from __future__ import annotations

import os
from typing import Optional

#: The variable Fast DDS 2 reads its XML profiles from, when the participant is made.
PROFILES_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: The node's profiles, in the share directory's config/.
NODE_PROFILES = 'fastdds_node.xml'


def use_node_profiles(config_folder: Optional[str]) -> Optional[str]:
    """Before ROS starts: make the process's DDS entities take the node's profiles.
    Returns what to log when it does not: the user's own profiles file is kept as it is,
    and without the file Fast DDS's defaults stay."""
    path = os.path.join(config_folder or '', NODE_PROFILES)
    if os.environ.get(PROFILES_VARIABLE) not in (None, '', path):
        return (f'{PROFILES_VARIABLE} is set: its Fast DDS profiles are used as they are, '
                f'not the node\'s {NODE_PROFILES} (its frequent heartbeats and deep report '
                'queues)')
    if config_folder is None or not os.path.isfile(path):
        return (f'{NODE_PROFILES} not found: Fast DDS heartbeats every 3 s, so the answers '
                'may wait that long for acknowledgements')
    os.environ[PROFILES_VARIABLE] = path
    return None
