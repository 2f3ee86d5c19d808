"""Message classes by type name, as the graph and rosbag2 metadata name them."""

from __future__ import annotations

import importlib


def get_message(type_name: str) -> type:
    """The generated message class for ``type_name``.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (as the graph and rosbag2 name it) or ``pkg/Type``.

    Returns
    -------
    type
        The message class.

    Raises
    ------
    ValueError
        Naming the type, when the name is malformed or no such message is installed.

    Examples
    --------
    >>> get_message("sensor_msgs/msg/JointState").__name__
    'JointState'
    >>> get_message("geometry_msgs/WrenchStamped").__name__
    'WrenchStamped'
    >>> get_message("sensor_msgs/msg/NoSuchThing")
    Traceback (most recent call last):
    ...
    ValueError: message type 'sensor_msgs/msg/NoSuchThing' is not installed: package sensor_msgs has no message NoSuchThing
    """
    parts = type_name.strip("/").split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    package, _, name = parts
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError:
        raise ValueError(f"message type {type_name!r} is not installed: no package {package}") from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(cls, "get_fields_and_field_types"):
        raise ValueError(f"message type {type_name!r} is not installed: package {package} has no "
                         f"message {name}") from None
    return cls
