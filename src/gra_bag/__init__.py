"""The bag layer: MCAP files in the rosbag2 layout, written by the recorder and read by replay
and play through one reader.

Modules, one idea each:

* :mod:`gra_bag.mcap_format`: the MCAP magic, opcodes and record layouts used here;
* :mod:`gra_bag.msgdefs`: message definitions and type hashes from the installed packages;
* :mod:`gra_bag.qos`: the rosbag2 ``offered_qos_profiles`` YAML, from :mod:`gra_contract.qos`;
* :mod:`gra_bag.writer`: :class:`BagWriter`;
* :mod:`gra_bag.scanner`: one crash-tolerant forward pass over an MCAP file's records;
* :mod:`gra_bag.reader`: :func:`read_bag` (bulk decoding to numpy), :func:`index_bag` and
  :func:`iter_messages` (raw payloads, for play);
* :mod:`gra_bag.runinfo`: the gra-sil metadata records of a run bag (the scenario as JSON).

The names below are the layer's public API.
"""

from gra_bag.errors import BagError
from gra_bag.mcap_format import FLOAT64_MULTIARRAY, MCAP_MAGIC, is_mcap
from gra_bag.msgdefs import message_definition, normalise_type, type_hash
from gra_bag.qos import ROSBAG2_DEFAULT, offered_qos_yaml, qos_profile_dict
from gra_bag.reader import (
    BagData,
    BagIndex,
    RawTopic,
    TopicArray,
    index_bag,
    iter_messages,
    read_bag,
)
from gra_bag.runinfo import (
    END_RECORD,
    RUN_RECORD,
    SCENARIO_RECORD,
    scenario_from_metadata,
    scenario_metadata,
)
from gra_bag.scanner import Attachment
from gra_bag.writer import DEFAULT_CHUNK_SIZE, ROSBAG2_METADATA_VERSION, BagWriter

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "FLOAT64_MULTIARRAY",
    "MCAP_MAGIC",
    "ROSBAG2_DEFAULT",
    "ROSBAG2_METADATA_VERSION",
    "END_RECORD",
    "RUN_RECORD",
    "SCENARIO_RECORD",
    "Attachment",
    "BagData",
    "BagError",
    "BagIndex",
    "BagWriter",
    "RawTopic",
    "TopicArray",
    "index_bag",
    "is_mcap",
    "iter_messages",
    "message_definition",
    "normalise_type",
    "offered_qos_yaml",
    "qos_profile_dict",
    "read_bag",
    "scenario_from_metadata",
    "scenario_metadata",
    "type_hash",
]
